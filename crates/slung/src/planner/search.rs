//! The global stage: RRT-Connect over [`Configuration`]s (the load's position, the
//! formation's heading and stretch), every configuration a rest state whose every
//! clearance is above the margin, then seeded shortcutting.
//!
//! RRT-Connect (Kuffner and LaValle 2000) grows a tree from the start and one from the
//! goal and tries to join them after every extension. It needs no cost-to-go, no
//! steering beyond straight lines in the configuration space, and finds the narrow
//! passages of the benchmark's windows in a few hundred samples (its configuration space
//! has at most seven dimensions); the local stage then optimises what it finds, so the
//! asymptotic optimality of RRT* would buy nothing the collocation does not.

use super::formation::{Configuration, Formation};
use crate::math::SplitMix64;
use crate::numfmt::Num;
use crate::world::{Environment, least_clearance};

/// Settings of the search.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchSettings {
    /// Seed of the sampler and the shortcutting.
    pub seed: u64,
    /// Samples before the search gives up. Default 100,000.
    pub max_samples: usize,
    /// The longest extension of a tree (m, in [`Formation::distance`]). Default 0.25.
    pub step: f64,
    /// Configurations along an edge are checked this far apart (m, in
    /// [`Formation::distance`], so no body moves farther between two checks). Default
    /// 0.01.
    pub resolution: f64,
    /// Every clearance of a searched configuration at least the margin plus this (m),
    /// room the local stage needs between the path's configurations (at most half of
    /// what the start and the goal leave above the margin). Default 0.02.
    pub inflation: f64,
    /// Shortcut attempts on the path found. Default 300.
    pub shortcuts: usize,
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self {
            seed: 1,
            max_samples: 100_000,
            step: 0.25,
            resolution: 0.01,
            inflation: 0.02,
            shortcuts: 300,
        }
    }
}

/// A path of configurations from the start to the goal, each a rest state clear of
/// every obstacle by the margin plus the inflation, and every straight edge between
/// consecutive ones too.
#[derive(Clone, Debug)]
pub struct GlobalPath {
    /// The configurations, start and goal included.
    pub configurations: Vec<Configuration>,
    /// Samples drawn.
    pub samples: usize,
    /// Nodes in both trees when they joined.
    pub nodes: usize,
    /// Edges the shortcutting removed.
    pub shortcut: usize,
}

/// Why the search found no path.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SearchError {
    /// The start or the goal configuration is not clear by the margin plus the
    /// inflation, or is no rest state.
    #[error("planner: the {which} is not a free rest state: {why}")]
    End {
        /// `start` or `goal`.
        which: &'static str,
        /// What is wrong with it.
        why: String,
    },
    /// No path within the samples.
    #[error(
        "planner: no path after {samples} samples ({nodes} configurations searched); the start's tree got to ({x}, {y}, {z}), {gap} m from the goal, where the narrowest passage found was {clearance}",
        x = Num(round(reached[0])), y = Num(round(reached[1])), z = Num(round(reached[2])), gap = Num(round(*gap))
    )]
    NoPath {
        /// Samples drawn.
        samples: usize,
        /// Configurations in both trees.
        nodes: usize,
        /// The start tree's load position nearest the goal.
        reached: [f64; 3],
        /// Its distance from the goal's load position (m).
        gap: f64,
        /// The tightest clearance of a blocked step from there.
        clearance: String,
    },
}

/// An angle brought into `[-pi, pi]`.
fn wrap(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    a - tau * ((a + std::f64::consts::PI) / tau).floor()
}

fn round(v: f64) -> f64 {
    (v * 1e3).round() / 1e3
}

struct Tree {
    nodes: Vec<Configuration>,
    parents: Vec<usize>,
}

impl Tree {
    fn new(root: Configuration) -> Self {
        Self {
            nodes: vec![root],
            parents: vec![0],
        }
    }
    fn nearest(&self, f: &Formation, c: &Configuration) -> usize {
        let mut best = (0, f64::INFINITY);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = f.distance(n, c);
            if d < best.1 {
                best = (i, d);
            }
        }
        best.0
    }
    fn push(&mut self, c: Configuration, parent: usize) -> usize {
        self.nodes.push(c);
        self.parents.push(parent);
        self.nodes.len() - 1
    }
    /// From node `i` back to the root.
    fn branch(&self, mut i: usize) -> Vec<Configuration> {
        let mut out = vec![self.nodes[i]];
        while i != 0 {
            i = self.parents[i];
            out.push(self.nodes[i]);
        }
        out
    }
}

/// The search's view of the world: what is free, and what blocked it.
struct Space<'a> {
    formation: &'a Formation,
    env: &'a Environment,
    floor: f64,
    resolution: f64,
    /// The configuration space's box: load position, heading, stretch, skew.
    low: [f64; 7],
    high: [f64; 7],
    /// The direction from the start's load to the goal's (rad about the vertical).
    way: f64,
}

impl Space<'_> {
    fn free(&self, c: &Configuration) -> bool {
        self.formation
            .clearance(self.env, c)
            .is_some_and(|v| v >= self.floor)
    }

    /// Whether the straight edge from `a` to `b` is free at the resolution (`a`
    /// assumed free), and the last free configuration on it.
    fn edge(&self, a: &Configuration, b: &Configuration) -> Result<(), Configuration> {
        let d = self.formation.distance(a, b);
        let steps = (d / self.resolution).ceil().max(1.0) as usize;
        for k in 1..=steps {
            let c = a.lerp(b, k as f64 / steps as f64);
            if !self.free(&c) {
                return Err(c);
            }
        }
        Ok(())
    }

    /// A sample of the box: half of them in the start's shape (so the trees change
    /// formation only where they have to); of a shapeable formation a quarter lined up
    /// along the way from the start to the goal (stretched along one axis, squeezed
    /// along the other, turned so that the first axis points along the way: the shape
    /// a gap across the way needs); the rest uniform.
    fn sample(&self, rng: &mut SplitMix64) -> Configuration {
        let u: [f64; 7] = std::array::from_fn(|k| self.low[k] + rng.unit() * (self.high[k] - self.low[k]));
        let mut c = Configuration {
            load: [u[0], u[1], u[2]],
            heading: u[3],
            stretch: [u[4], u[5]],
            skew: u[6],
        };
        let pick = rng.unit();
        if pick < 0.5 {
            return Configuration::at(c.load);
        }
        if pick < 0.75 && self.formation.shapeable() {
            c.stretch = [
                1.0 + rng.unit() * (self.high[4] - 1.0).max(0.0),
                0.05 + 0.45 * rng.unit(),
            ];
            let back = if c.heading > 0.0 {
                std::f64::consts::PI
            } else {
                0.0
            };
            c.heading = wrap(self.way - c.skew + 0.2 * rng.symmetric() + back);
        }
        c
    }
}

enum Step {
    Reached(usize),
    Advanced(usize),
    Trapped(Option<Configuration>),
}

fn extend(space: &Space<'_>, tree: &mut Tree, target: &Configuration, step: f64) -> Step {
    let near = tree.nearest(space.formation, target);
    let from = tree.nodes[near];
    let d = space.formation.distance(&from, target);
    let (to, reached) = if d <= step {
        (*target, true)
    } else {
        (from.lerp(target, step / d), false)
    };
    if let Err(blocked) = space.edge(&from, &to) {
        return Step::Trapped(Some(blocked));
    }
    if space.formation.rest(&to).is_none() {
        return Step::Trapped(None);
    }
    let i = tree.push(to, near);
    if reached {
        Step::Reached(i)
    } else {
        Step::Advanced(i)
    }
}

/// Searches for a path from `start` to `goal` (both configurations of `formation`)
/// through `env` with every clearance at or above `margin` plus the inflation.
pub fn search(
    formation: &Formation,
    env: &Environment,
    margin: f64,
    start: Configuration,
    goal: Configuration,
    settings: &SearchSettings,
) -> Result<GlobalPath, SearchError> {
    // The room is what the start and the goal leave (half of it; a team whose start
    // formation is tighter than the room can still search with its own).
    let own = |c: &Configuration| formation.clearance(env, c).unwrap_or(f64::NEG_INFINITY);
    let spare = own(&start).min(own(&goal)) - margin;
    let floor = margin + settings.inflation.min(0.5 * spare).max(0.0);
    let (low, high) = search_box(formation, env, &start, &goal);
    let space = Space {
        formation,
        env,
        floor,
        resolution: settings.resolution,
        low,
        high,
        way: (goal.load[1] - start.load[1]).atan2(goal.load[0] - start.load[0]),
    };
    for (which, c) in [("start", &start), ("goal", &goal)] {
        let why = match formation.state(c) {
            None => Some("a cable would lean beyond 60 degrees".to_string()),
            Some(x) => match least_clearance(formation.team(), env, &x) {
                Some(t) if t.value < margin => Some(format!("{t}, below the margin {} m", Num(margin))),
                _ if formation.rest(c).is_none() => Some("its cables cannot hold the load at rest".into()),
                _ => None,
            },
        };
        if let Some(why) = why {
            return Err(SearchError::End { which, why });
        }
    }
    let mut rng = SplitMix64(settings.seed ^ 0x5EA7_C4ED);
    let mut trees = [Tree::new(start), Tree::new(goal)];
    // The start tree's node nearest the goal, and what blocked a step from it.
    let mut closest = (f64::INFINITY, start.load);
    let mut blocked_near: Option<Configuration> = None;
    let mut joined = None;
    let mut samples = 0;
    // Every few samples the start tree aims at the goal itself.
    while samples < settings.max_samples {
        samples += 1;
        let from_start = samples % 2 == 1;
        let a = if from_start { 0 } else { 1 };
        let target = if from_start && samples % 10 == 1 {
            goal
        } else {
            space.sample(&mut rng)
        };
        let (ta, tb) = {
            let [t0, t1] = &mut trees;
            if a == 0 { (t0, t1) } else { (t1, t0) }
        };
        let new = match extend(&space, ta, &target, settings.step) {
            Step::Trapped(blocked) => {
                if from_start && let Some(c) = blocked {
                    let gap = crate::math::norm(crate::math::sub(c.load, goal.load));
                    if blocked_near
                        .is_none_or(|b| gap < crate::math::norm(crate::math::sub(b.load, goal.load)))
                    {
                        blocked_near = Some(c);
                    }
                }
                continue;
            }
            Step::Reached(i) | Step::Advanced(i) => i,
        };
        let q = ta.nodes[new];
        if from_start {
            let gap = crate::math::norm(crate::math::sub(q.load, goal.load));
            if gap < closest.0 {
                closest = (gap, q.load);
            }
        }
        // Connect: the other tree grows towards the new node until it reaches it or
        // is blocked.
        loop {
            match extend(&space, tb, &q, settings.step) {
                Step::Reached(j) => {
                    joined = Some(if a == 0 { (new, j) } else { (j, new) });
                    break;
                }
                Step::Advanced(_) => continue,
                Step::Trapped(_) => break,
            }
        }
        if joined.is_some() {
            break;
        }
    }
    let nodes = trees[0].nodes.len() + trees[1].nodes.len();
    let Some((i, j)) = joined else {
        let clearance = blocked_near
            .and_then(|c| formation.state(&c))
            .and_then(|x| least_clearance(formation.team(), env, &x))
            .map_or(
                "none (no step was blocked by an obstacle: the formations there cannot hold the load)".into(),
                |t| t.to_string(),
            );
        return Err(SearchError::NoPath {
            samples,
            nodes,
            reached: closest.1,
            gap: closest.0,
            clearance,
        });
    };
    let mut path = trees[0].branch(i);
    path.reverse();
    path.extend(trees[1].branch(j).into_iter().skip(1));
    let before = path.len();
    shortcut(&space, &mut path, settings.shortcuts, &mut rng);
    Ok(GlobalPath {
        shortcut: before - path.len(),
        configurations: path,
        samples,
        nodes,
    })
}

/// Seeded shortcutting: a straight free edge between two configurations of the path
/// replaces the ones between them.
fn shortcut(space: &Space<'_>, path: &mut Vec<Configuration>, attempts: usize, rng: &mut SplitMix64) {
    for _ in 0..attempts {
        if path.len() < 3 {
            return;
        }
        let a = (rng.unit() * path.len() as f64) as usize;
        let b = (rng.unit() * path.len() as f64) as usize;
        let (a, b) = (a.min(b), a.max(b).min(path.len() - 1));
        if b < a + 2 {
            continue;
        }
        if space.edge(&path[a], &path[b]).is_ok() {
            path.drain(a + 1..b);
        }
    }
}

/// The box the search samples: the load inside the bounds (or, without bounds, 2 m
/// around the start and the goal, 1 m vertically), headings in `[-pi, pi]`, stretches
/// from a twentieth of the start's to the widest the cables may allow, skews in
/// `[-pi/2, pi/2]`.
fn search_box(
    formation: &Formation,
    env: &Environment,
    start: &Configuration,
    goal: &Configuration,
) -> ([f64; 7], [f64; 7]) {
    let mut low = [0.0; 7];
    let mut high = [0.0; 7];
    for k in 0..3 {
        let (a, b) = (start.load[k].min(goal.load[k]), start.load[k].max(goal.load[k]));
        let pad = if k == 2 { 1.0 } else { 2.0 };
        low[k] = a - pad;
        high[k] = b + pad;
        if let Some(bounds) = env.bounds() {
            low[k] = bounds.min[k];
            high[k] = bounds.max[k];
        }
    }
    let pi = std::f64::consts::PI;
    let stretch = formation.max_stretch();
    if formation.shapeable() {
        (low[3], high[3]) = (-pi, pi);
        (low[4], high[4]) = (0.05, stretch[0]);
        (low[5], high[5]) = (0.05, stretch[1]);
        (low[6], high[6]) = (-0.5 * pi, 0.5 * pi);
    } else {
        (low[3], high[3]) = (-pi, pi);
        (low[4], high[4]) = (1.0, 1.0);
        (low[5], high[5]) = (1.0, 1.0);
    }
    (low, high)
}
