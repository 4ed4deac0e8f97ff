//! Contact regions: the one definition of "an object" on a board of agents that every runner
//! shares (`ncasense infer`, `eval`, the live session, the several-objects experiment).
//!
//! A region is a set of contact cells (reading > 0) connected through the model's
//! neighbourhood (8 cells for Chebyshev, 4 for Manhattan): agents of different regions never
//! share a contact cell, so a region is what a decentralized board can call one object. Its
//! estimate is the mean of its agents' estimates (board mm for the absolute variant, tiles for
//! the relative one). It lives here, below the device and evaluation crates, so that the live
//! session and the experiments call the same code.

use ncasense_agent::Neighbourhood;
use ncasense_model::NcaModel;

/// The connected regions of the `true` cells of a `rows x cols` mask (row-major indices, in
/// order of their first cell), through side neighbours and, with `diagonal`, corners too.
/// Cells past `mask`'s end, or past `rows * cols`, are not contact.
pub fn regions(mask: &[bool], rows: usize, cols: usize, diagonal: bool) -> Vec<Vec<usize>> {
    let cells = mask.len().min(rows.saturating_mul(cols));
    let mut label = vec![usize::MAX; cells];
    let mut out: Vec<Vec<usize>> = Vec::new();
    for start in 0..cells {
        if !mask[start] || label[start] != usize::MAX {
            continue;
        }
        let id = out.len();
        let mut region = vec![start];
        label[start] = id;
        let mut i = 0;
        while i < region.len() {
            let (r, c) = (region[i] / cols, region[i] % cols);
            i += 1;
            for dr in -1i64..=1 {
                for dc in -1i64..=1 {
                    if (dr == 0 && dc == 0) || (!diagonal && dr != 0 && dc != 0) {
                        continue;
                    }
                    let (nr, nc) = (r as i64 + dr, c as i64 + dc);
                    if nr < 0 || nc < 0 || nr >= rows as i64 || nc >= cols as i64 {
                        continue;
                    }
                    let k = nr as usize * cols + nc as usize;
                    if k < cells && mask[k] && label[k] == usize::MAX {
                        label[k] = id;
                        region.push(k);
                    }
                }
            }
        }
        region.sort_unstable();
        out.push(region);
    }
    out
}

/// Whether `model`'s regions connect through corners (its neighbourhood is Chebyshev).
pub fn connects_diagonally(model: &NcaModel) -> bool {
    model.config.neighbourhood == Neighbourhood::Chebyshev
}

/// The contact regions of `reading` (> 0 is contact) through `model`'s neighbourhood.
pub fn contact_regions(model: &NcaModel, reading: &[f32], rows: usize, cols: usize) -> Vec<Vec<usize>> {
    let mask: Vec<bool> = reading.iter().map(|&v| v > 0.0).collect();
    regions(&mask, rows, cols, connects_diagonally(model))
}

/// The mean of `points` (`[0, 0]` for none).
pub fn mean_point(points: impl Iterator<Item = [f32; 2]>) -> [f32; 2] {
    let (mut s, mut n) = ([0.0f64; 2], 0usize);
    for p in points {
        s[0] += p[0] as f64;
        s[1] += p[1] as f64;
        n += 1;
    }
    let n = n.max(1) as f64;
    [(s[0] / n) as f32, (s[1] / n) as f32]
}

/// One estimate per connected contact region of `reading` (> 0 is contact; regions through
/// `model`'s neighbourhood, in order of their first cell): the mean of the region's `agents`
/// (each agent's estimate, row-major, as `Inference::estimate` gives them). What `ncasense
/// infer` and `eval` print as `"objects"`, and `live --json` on boards bigger than 4x4.
pub fn object_estimates(
    model: &NcaModel,
    reading: &[f32],
    agents: &[[f32; 2]],
    rows: usize,
    cols: usize,
) -> Vec<[f32; 2]> {
    contact_regions(model, reading, rows, cols)
        .iter()
        .map(|r| mean_point(r.iter().filter_map(|&k| agents.get(k).copied())))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ncasense_model::NcaConfig;
    use rand::SeedableRng;

    #[test]
    fn regions_follow_the_neighbourhood() {
        // 3x3: (0,0) and (1,1) touch at a corner; (2,2) touches (1,1) at a corner too.
        let mask = [true, false, false, false, true, false, false, false, true];
        assert_eq!(regions(&mask, 3, 3, true), vec![vec![0, 4, 8]]);
        assert_eq!(regions(&mask, 3, 3, false), vec![vec![0], vec![4], vec![8]]);
        let bar = [true, true, false, false, false, false, false, true, true];
        assert_eq!(regions(&bar, 3, 3, true), vec![vec![0, 1], vec![7, 8]]);
        // A short mask: the missing cells are not contact.
        assert_eq!(regions(&[true, true], 3, 3, true), vec![vec![0, 1]]);
        assert!(regions(&[], 3, 3, true).is_empty());
    }

    #[test]
    fn each_region_gets_the_mean_of_its_agents() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let model = NcaModel::random(NcaConfig::paper_relative(), 0.1, &mut rng);
        // 2x4: cells 0, 1 one region, cell 7 another (Chebyshev: 1 and 7 do not touch).
        let reading = [1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5];
        let agents: Vec<[f32; 2]> = (0..8).map(|k| [k as f32, -(k as f32)]).collect();
        assert_eq!(object_estimates(&model, &reading, &agents, 2, 4), vec![[0.5, -0.5], [7.0, -7.0]]);
        assert!(object_estimates(&model, &[0.0; 8], &agents, 2, 4).is_empty(), "no contact, no object");
    }
}
