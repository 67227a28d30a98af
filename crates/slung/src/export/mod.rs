//! The team and its plans in the formats of the tools users fly with: a MuJoCo model
//! (`mjcf`) whose dynamics are MODEL.md's, and each quadrotor's planned path as the
//! piecewise polynomials a Crazyflie flies (`crazyflie`).
//!
//! ```
//! let team = slung::Team::open("paper3").unwrap();
//! let eq = slung::symmetric_formation(&team, 0.5, [0.0; 3], 0.0).unwrap();
//! let xml = slung::export::mjcf(&team, None, (&eq.state, &eq.input), &Default::default()).unwrap();
//! assert!(xml.contains("<spatial name=\"cable2\""));
//! ```

mod crazyflie;
mod mjcf;

pub use crazyflie::{
    CrazyflieTrajectory, MEMORY_PIECES, Piece, crazyflie_trajectories, crazyflie_trajectory,
};
pub use mjcf::{MjcfSettings, POINT_LOAD_INERTIA, mjcf, mujoco_state};

/// Why an export could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A value out of range (named in the message).
    #[error("{0}")]
    Invalid(String),
    /// Something the target format cannot represent as slung's model.
    #[error("{0}")]
    Unsupported(String),
}
