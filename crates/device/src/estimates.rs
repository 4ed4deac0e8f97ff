//! The agents' estimates as an onlooker hears them at one moment, in mm on the board frame
//! (SPEC §1: origin at the board centre, +y up): what a board of separate agent nodes reports
//! (`ncasense swarm run` and `swarm watch`), in the form the consumers beside the swarm crate
//! (the ROS 2 bridge, the browser dashboard) take it. It lives here, a layer below all three,
//! so that none of them has to know the others.

use std::time::Duration;

/// One moment's estimates of a `rows x cols` board of agents.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct HeardEstimates {
    /// Time since the start of the run.
    pub at: Duration,
    /// Rows of agents.
    pub rows: usize,
    /// Columns of agents.
    pub cols: usize,
    /// Each agent's own estimate (x, y) mm, row-major, `rows * cols` entries; `None` for an
    /// agent not heard within the timeout (dead, frozen, cut off) or whose estimate does not
    /// count (a relative-variant agent without contact).
    pub agents: Vec<Option<[f32; 2]>>,
    /// The mean of the counted agents' estimates, mm (`None`: none counted).
    pub mean: Option<[f32; 2]>,
    /// Root-mean-square distance of the counted estimates from the mean, mm.
    pub spread: Option<f32>,
    /// The 90 % radius around the mean, mm, from the spread by the model's calibration (`None`:
    /// uncalibrated, or none counted).
    pub radius90: Option<f32>,
    /// Agents heard within the timeout (counted or not).
    pub heard: usize,
    /// The true centre, mm, when the source knows it.
    pub truth: Option<[f32; 2]>,
}

impl HeardEstimates {
    /// The counted agents' estimates, row-major (the silent ones left out).
    pub fn counted(&self) -> impl Iterator<Item = [f32; 2]> + '_ {
        self.agents.iter().flatten().copied()
    }
}
