//! Fault injection for the batch tests: `MARKERSKIN_INJECT_FAULT=KIND:STIMULUS:FRAME` makes the
//! GPU fail while rendering frame FRAME of the first stimulus whose id contains STIMULUS, once
//! per process. KIND `device-lost` destroys the device for real (wgpu then reports it lost,
//! as after a driver reset); `out-of-memory` fails the frame as an allocation the device
//! refused would, since no portable call makes a device run out of memory on demand.

use super::GpuContext;
use crate::error::{Error, GpuFault, Result};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;

/// The environment variable that asks for an injected fault (`KIND:STIMULUS:FRAME`).
pub const FAULT_ENV: &str = "MARKERSKIN_INJECT_FAULT";

/// What an injected fault does to the GPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    /// `device-lost`: the device is destroyed, so wgpu reports it lost.
    DeviceLost,
    /// `out-of-memory`: the frame fails as a refused allocation would.
    OutOfMemory,
}

/// One fault to inject, as parsed from [`FAULT_ENV`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Fault {
    /// What the fault does.
    pub kind: FaultKind,
    /// A substring of the stimulus id; the first stimulus containing it is hit.
    pub stimulus: String,
    /// The frame index (0-based) of that stimulus at which the fault fires.
    pub frame: usize,
}

impl Fault {
    /// Parses `KIND:STIMULUS:FRAME`; a malformed spec is an `Error::Invalid` naming [`FAULT_ENV`].
    pub fn parse(text: &str) -> Result<Fault> {
        let bad = |why: &str| {
            Error::invalid(
                "fault injection",
                format!(
                    "{FAULT_ENV}='{text}': {why} (want device-lost|out-of-memory:STIMULUS:FRAME)"
                ),
            )
        };
        let mut parts = text.trim().splitn(3, ':');
        let kind = match parts.next() {
            Some("device-lost") => FaultKind::DeviceLost,
            Some("out-of-memory") => FaultKind::OutOfMemory,
            _ => return Err(bad("unknown kind")),
        };
        let stimulus = parts.next().ok_or_else(|| bad("no stimulus"))?.to_string();
        let frame = parts
            .next()
            .and_then(|f| f.parse().ok())
            .ok_or_else(|| bad("no frame number"))?;
        Ok(Fault {
            kind,
            stimulus,
            frame,
        })
    }
}

static FIRED: AtomicBool = AtomicBool::new(false);

/// The fault the environment asks for, parsed once; a malformed one is an error.
pub fn injected() -> Result<Option<&'static Fault>> {
    static FAULT: OnceLock<std::result::Result<Option<Fault>, String>> = OnceLock::new();
    let parsed = FAULT.get_or_init(|| match std::env::var(FAULT_ENV) {
        Ok(text) => Fault::parse(&text).map(Some).map_err(|e| e.to_string()),
        Err(_) => Ok(None),
    });
    parsed
        .as_ref()
        .map(Option::as_ref)
        .map_err(|e| Error::invalid("fault injection", e.clone()))
}

/// Called before each GPU frame: fires the injected fault when this is its stimulus and frame.
pub fn at_frame(ctx: &GpuContext, stimulus: &str, frame: usize) -> Result<()> {
    let Some(fault) = injected()? else {
        return Ok(());
    };
    if frame != fault.frame
        || !stimulus.contains(&fault.stimulus)
        || FIRED.swap(true, Ordering::SeqCst)
    {
        return Ok(());
    }
    match fault.kind {
        FaultKind::DeviceLost => {
            ctx.device.destroy();
            Ok(())
        }
        FaultKind::OutOfMemory => Err(Error::gpu(
            GpuFault::OutOfMemory,
            format!(
                "out of memory on '{}' at frame {frame} (injected by {FAULT_ENV})",
                ctx.report.name
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs_parse_or_say_what_is_wrong() {
        let f = Fault::parse("device-lost:amp1.50:3").unwrap();
        assert_eq!(
            (f.kind, f.stimulus.as_str(), f.frame),
            (FaultKind::DeviceLost, "amp1.50", 3)
        );
        assert_eq!(
            Fault::parse("out-of-memory:x:0").unwrap().kind,
            FaultKind::OutOfMemory
        );
        for bad in [
            "",
            "melt:x:1",
            "device-lost",
            "device-lost:x",
            "device-lost:x:y",
        ] {
            let e = Fault::parse(bad).unwrap_err().to_string();
            assert!(e.contains(FAULT_ENV), "{e}");
        }
    }
}
