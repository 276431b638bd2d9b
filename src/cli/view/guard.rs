//! The viewer's event loop, guarded against the window system going away under it.

use super::App;
use crate::error::{Error, GpuFault};
use anyhow::Result;
use winit::event_loop::EventLoop;

/// Runs the viewer's event loop. winit and wgpu panic when the window system goes away under
/// them (the display closed, the X connection lost, the surface no longer presentable): that is
/// said as one line with the GPU-fault exit code, as a missing window system is, not as a
/// panic. The panic's own message is kept for the line instead of printed.
pub(super) fn run_until_the_window_system_fails(
    event_loop: EventLoop<()>,
    app: &mut App,
) -> Result<()> {
    let caught = std::sync::Arc::new(std::sync::Mutex::new(None::<String>));
    let slot = caught.clone();
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let payload = info.payload();
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        let at = info
            .location()
            .map_or(String::new(), |l| format!(" at {l}"));
        if let Ok(mut s) = slot.lock() {
            s.get_or_insert(format!("{message}{at}"));
        }
    }));
    let ran = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| event_loop.run_app(app)));
    std::panic::set_hook(previous);
    match ran {
        Ok(r) => Ok(r?),
        Err(_) => {
            let why = caught
                .lock()
                .ok()
                .and_then(|mut s| s.take())
                .unwrap_or_default();
            Err(Error::gpu(
                GpuFault::NoDevice,
                format!(
                    "view: the window system or the device failed while showing: {}",
                    why.replace('\n', " ")
                ),
            )
            .into())
        }
    }
}
