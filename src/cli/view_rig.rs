//! `view --rig`: the mesh's own blendshape rig played through the GPU engine. Each frame's
//! markers (the take's, or live ones) are solved for the rig's weights (`rig::solve`, causal) and
//! posed by the engine through the rig's virtual markers (`rig::RigDrive`), head pose included.

use crate::bind::{Binding, Method};
use crate::deform::frames::{FrameBatch, FrameMapper};
use crate::experiment::chain::Prepared;
use crate::rig::{solve_take, BlendshapeSolver, RigBasis, RigDrive, SolveOptions};
use anyhow::{Context, Result};
use glam::DVec3;

/// The rig's solve and drive, and the scratch of one live frame.
pub(super) struct RigPlay {
    basis: RigBasis,
    drive: RigDrive,
    solver: BlendshapeSolver,
    markers: Vec<[f32; 3]>,
    /// The basis' markers resolved against the retarget, once.
    mapper: FrameMapper<'static>,
}

impl RigPlay {
    /// The play of `p`'s mesh, which must carry morph targets.
    pub fn new(p: &Prepared) -> Result<RigPlay> {
        let basis = RigBasis::of_markers(&p.mesh, &p.retarget).context("--rig")?;
        let drive = RigDrive::new(&p.mesh)?;
        let opts = SolveOptions::default();
        let solver = BlendshapeSolver::new(&basis, &opts, &vec![0.0; basis.shapes.len()])?;
        Ok(RigPlay {
            markers: vec![[0.0; 3]; basis.markers.len()],
            mapper: FrameMapper::owned(p.retarget.clone(), &basis.markers)?,
            basis,
            drive,
            solver,
        })
    }

    /// The binding the engine runs: the drive's virtual markers and influences.
    pub fn binding(&self, p: &Prepared) -> Binding {
        let mut b = p.binding.clone();
        b.options.method = Method::Rig;
        b.marker_names = self.drive.marker_names.clone();
        b.influences = self.drive.influences.clone();
        b
    }

    /// Every frame of the take solved and driven, with the head poses of `heads`.
    pub fn batch(&self, p: &Prepared, heads: &FrameBatch) -> Result<FrameBatch> {
        let curves = solve_take(&p.take, &p.retarget, &self.basis, &SolveOptions::default())?;
        let m = self.drive.markers();
        let mut deltas = vec![[0.0f32; 3]; curves.frames() * m];
        for (f, out) in deltas.chunks_exact_mut(m).enumerate() {
            let w: Vec<f64> = curves.frame(f).iter().map(|&w| f64::from(w)).collect();
            self.drive.deltas(&w, out);
        }
        Ok(FrameBatch {
            markers: m,
            deltas,
            head: heads.head.clone(),
        })
    }

    /// One live frame: the retarget's markers in take space (`seen`) → the drive's
    /// displacements in `out`.
    pub fn frame(&mut self, seen: &[DVec3], out: &mut Vec<[f32; 3]>) -> Result<()> {
        self.mapper.map(seen, &mut self.markers)?;
        let weights = self.solver.solve_frame(&self.markers)?.weights;
        out.resize(self.drive.markers(), [0.0; 3]);
        self.drive.deltas(weights, out);
        Ok(())
    }
}
