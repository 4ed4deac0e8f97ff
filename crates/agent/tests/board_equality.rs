//! A whole board run agent by agent with this crate ([`step_board`] and the fixed-size
//! [`Agent`]) equals an independent, straightforward implementation written from SPEC §3 in
//! `f64` (explicit conv2d sums over board coordinates, dense layers), at every cell and step,
//! for random weights and states, fire rate 1, both neighbourhoods and both variants.

use ncasense_agent::{
    assemble_block, step_board, Agent, AgentState, MlpWeights, Neighbourhood, StateLayout, UpdateRule, Variant,
};

/// SplitMix64: a tiny, well-known generator, so this crate needs no dependencies.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in `[-scale, scale)`.
    fn uniform(&mut self, scale: f32) -> f32 {
        ((self.next() >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0) * scale
    }
}

/// The reference: SPEC §3 step 1-4 literally, in f64, over the whole board.
struct Reference {
    layout: StateLayout,
    neighbourhood: Neighbourhood,
    variant: Variant,
    hidden_units: usize,
    w1: Vec<f64>,
    b1: Vec<f64>,
    w2: Vec<f64>,
    b2: Vec<f64>,
}

impl Reference {
    /// Filter `f` (0 identity, 1 Sobel-x, 2 Sobel-y) at tensor offset (`dy`, `dx`).
    fn kernel(&self, f: usize, dy: i64, dx: i64) -> f64 {
        let seen = match self.neighbourhood {
            Neighbourhood::Chebyshev => true,
            Neighbourhood::Manhattan => dy == 0 || dx == 0,
        };
        if !seen {
            return 0.0;
        }
        let smooth = [1.0, 2.0, 1.0];
        let diff = [-1.0, 0.0, 1.0];
        let (i, j) = ((dy + 1) as usize, (dx + 1) as usize);
        match f {
            0 => f64::from(u8::from(dy == 0 && dx == 0)),
            1 => smooth[i] * diff[j] / 8.0,
            _ => diff[i] * smooth[j] / 8.0,
        }
    }

    fn step(&self, rows: usize, cols: usize, state: &[f64]) -> Vec<f64> {
        let c = self.layout.channels();
        let pw = 3 * c;
        let mut next = state.to_vec();
        for row in 0..rows {
            for col in 0..cols {
                let at = (row * cols + col) * c;
                let sensor = state[at + self.layout.estimate + self.layout.constants];
                if self.variant == Variant::Relative && sensor <= 0.0 {
                    continue;
                }
                let mut features = vec![0.0; pw];
                for ch in 0..c {
                    for f in 0..3 {
                        let mut sum = 0.0;
                        for dy in -1i64..=1 {
                            for dx in -1i64..=1 {
                                let (r, q) = (row as i64 + dy, col as i64 + dx);
                                if r < 0 || q < 0 || r >= rows as i64 || q >= cols as i64 {
                                    continue;
                                }
                                sum += self.kernel(f, dy, dx) * state[(r as usize * cols + q as usize) * c + ch];
                            }
                        }
                        features[3 * ch + f] = sum;
                    }
                }
                let hidden: Vec<f64> = (0..self.hidden_units)
                    .map(|j| {
                        let z = self.b1[j] + (0..pw).map(|i| self.w1[j * pw + i] * features[i]).sum::<f64>();
                        z.max(0.0)
                    })
                    .collect();
                for k in 0..self.layout.update_width() {
                    let d = self.b2[k]
                        + (0..self.hidden_units).map(|j| self.w2[k * self.hidden_units + j] * hidden[j]).sum::<f64>();
                    // Outputs 0..E go to the estimate, the rest to the hidden channels.
                    let target = if k < self.layout.estimate {
                        k
                    } else {
                        self.layout.hidden_range().start + k - self.layout.estimate
                    };
                    next[at + target] += d;
                }
            }
        }
        next
    }
}

fn check_board(variant: Variant, neighbourhood: Neighbourhood, rows: usize, cols: usize, seed: u64) {
    let layout = StateLayout::paper(variant);
    let (c, pw, uw, hu) = (layout.channels(), layout.perception_width(), layout.update_width(), 32);
    let mut rng = SplitMix(seed);
    let w1: Vec<f32> = (0..hu * pw).map(|_| rng.uniform(0.15)).collect();
    let b1: Vec<f32> = (0..hu).map(|_| rng.uniform(0.15)).collect();
    let w2: Vec<f32> = (0..uw * hu).map(|_| rng.uniform(0.05)).collect();
    let b2: Vec<f32> = (0..uw).map(|_| rng.uniform(0.05)).collect();
    let weights = MlpWeights { hidden_units: hu, w1: &w1, b1: &b1, w2: &w2, b2: &b2 };
    let rule = UpdateRule::new(layout, neighbourhood, variant, weights).unwrap();
    let widen = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
    let reference = Reference {
        layout,
        neighbourhood,
        variant,
        hidden_units: hu,
        w1: widen(&w1),
        b1: widen(&b1),
        w2: widen(&w2),
        b2: widen(&b2),
    };
    // Random states; the relative variant gets both contact and non-contact cells.
    let mut state: Vec<f32> = (0..rows * cols * c).map(|_| rng.uniform(2.0)).collect();
    let mut expected = widen(&state);
    let mut next = vec![0.0f32; state.len()];
    for step in 0..12 {
        step_board(&rule, rows, cols, &state, |_, _| true, &mut next);
        expected = reference.step(rows, cols, &expected);
        for (i, (&got, &want)) in next.iter().zip(&expected).enumerate() {
            let tol = 1e-5 * want.abs().max(1.0);
            assert!(
                (f64::from(got) - want).abs() <= tol,
                "{variant:?} {neighbourhood:?} step {step} cell {} channel {}: {got} vs {want}",
                i / c,
                i % c
            );
        }
        std::mem::swap(&mut state, &mut next);
    }
    if variant == Variant::Relative {
        let sensor = layout.sensor_range().start;
        let contact = (0..rows * cols).filter(|&cell| state[cell * c + sensor] > 0.0).count();
        assert!(contact > 0 && contact < rows * cols, "both kinds of cell were exercised");
    }
}

#[test]
fn board_equals_reference_absolute_chebyshev() {
    check_board(Variant::Absolute, Neighbourhood::Chebyshev, 4, 4, 1);
}

#[test]
fn board_equals_reference_absolute_manhattan() {
    check_board(Variant::Absolute, Neighbourhood::Manhattan, 5, 3, 2);
}

#[test]
fn board_equals_reference_relative_chebyshev() {
    check_board(Variant::Relative, Neighbourhood::Chebyshev, 6, 7, 3);
}

#[test]
fn board_equals_reference_relative_manhattan() {
    check_board(Variant::Relative, Neighbourhood::Manhattan, 4, 4, 4);
}

/// The same board stepped by one fixed-size [`Agent`] per cell, each assembling its block from
/// the neighbours it can see, equals [`step_board`] exactly.
#[test]
fn fixed_size_agents_equal_the_board_step() {
    const C: usize = 15;
    let (rows, cols) = (4, 4);
    let layout = StateLayout::PAPER_ABSOLUTE;
    let mut rng = SplitMix(9);
    let (pw, uw, hu) = (layout.perception_width(), layout.update_width(), 16);
    let w1: Vec<f32> = (0..hu * pw).map(|_| rng.uniform(0.2)).collect();
    let b1: Vec<f32> = (0..hu).map(|_| rng.uniform(0.2)).collect();
    let w2: Vec<f32> = (0..uw * hu).map(|_| rng.uniform(0.1)).collect();
    let b2: Vec<f32> = (0..uw).map(|_| rng.uniform(0.1)).collect();
    let weights = MlpWeights { hidden_units: hu, w1: &w1, b1: &b1, w2: &w2, b2: &b2 };
    for neighbourhood in [Neighbourhood::Chebyshev, Neighbourhood::Manhattan] {
        let rule = UpdateRule::new(layout, neighbourhood, Variant::Absolute, weights).unwrap();
        let agent = Agent::<_, C>::new(rule).unwrap();
        let mut cells: Vec<AgentState<C>> =
            (0..rows * cols).map(|_| std::array::from_fn(|_| rng.uniform(3.0))).collect();
        for _ in 0..5 {
            let flat: Vec<f32> = cells.iter().flatten().copied().collect();
            let mut next = vec![0.0f32; flat.len()];
            step_board(&rule, rows, cols, &flat, |_, _| true, &mut next);
            let stepped: Vec<AgentState<C>> = (0..rows * cols)
                .map(|cell| {
                    let (row, col) = (cell / cols, cell % cols);
                    let seen: [Option<&AgentState<C>>; 9] = std::array::from_fn(|k| {
                        let (r, q) = (row as i64 + k as i64 / 3 - 1, col as i64 + k as i64 % 3 - 1);
                        let on_board = r >= 0 && q >= 0 && r < rows as i64 && q < cols as i64;
                        on_board.then(|| &cells[r as usize * cols + q as usize])
                    });
                    agent.update(&assemble_block(seen))
                })
                .collect();
            let stepped_flat: Vec<f32> = stepped.iter().flatten().copied().collect();
            assert_eq!(stepped_flat, next, "{neighbourhood:?}");
            cells = stepped;
        }
    }
}
