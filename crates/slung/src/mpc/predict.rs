//! What the NMPC knows of its loop before a step: the state at the control instant
//! predicted from the delayed measurement ([`LoopModel`]: latency, motor lag, the
//! observed disturbance), and the integral of the load's position error, which shifts
//! the whole reference by `-integral ξ` (a translated equilibrium or plan is one too).

use super::{Nmpc, Nodes};
use crate::control::loopmodel::{LoadIntegral, LoopModel};

/// What the NMPC remembers of its loop between steps.
#[derive(Debug)]
pub(super) struct LoopMemory {
    pub(super) model: LoopModel,
    integral: LoadIntegral,
}

impl LoopMemory {
    pub(super) fn new(model: LoopModel) -> Self {
        Self {
            model,
            integral: LoadIntegral::default(),
        }
    }
}

impl Nmpc {
    /// The state at `t` from the measurement `x` (of `max(t - latency, 0)`), and the
    /// reference's shift by the load's integral; updates the loop's memory.
    pub(super) fn predict(&self, nodes: &mut Nodes, t: f64, x: &[f64]) -> (Vec<f64>, [f64; 3]) {
        let mem = &mut nodes.memory;
        let state = mem.model.measured(t, x);
        let shift = match self.settings.integral {
            Some(k) => {
                let lay = self.team.layout();
                let l = lay.load_position();
                let mut xr = vec![0.0; lay.state_len()];
                self.reference.state(t.min(self.reference.end()), &mut xr);
                let e: [f64; 3] = std::array::from_fn(|j| state[l.start + j] - xr[l.start + j]);
                mem.integral
                    .update(t, e, self.settings.integral_zone)
                    .map(|v| -k * v)
            }
            None => [0.0; 3],
        };
        (state, shift)
    }
}
