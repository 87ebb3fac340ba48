//! Which lane variant steps a model fastest on this processor, found by timing it
//! ([`LaneChoice::probe`]). Every variant gives the same bits (the lanes module's contract), so
//! the choice changes only the speed, never a result, and a noisy probe costs at worst some
//! speed. The widest instruction set is not always the fastest: where gather instructions are
//! slow (they are on some AMD processors), the AVX2 arithmetic with scalar loads into lanes
//! ([`InstructionSet::Avx2Loads`]) outruns the same arithmetic with gathers.

use super::InstructionSet;
use std::time::Instant;

/// The most rounds a probe takes.
pub const MAX_ROUNDS: usize = 15;

/// The lane variant chosen for a model and what each candidate took.
#[derive(Debug, Clone, PartialEq)]
pub struct LaneChoice {
    pub chosen: InstructionSet,
    /// Each candidate's shortest time for one step, s, in [`InstructionSet::available`]'s order.
    pub step_s: Vec<(InstructionSet, f64)>,
    /// Timed steps per candidate.
    pub rounds: usize,
}

impl LaneChoice {
    /// Times `step` (one step of the model with the given variant) for each lane variant this
    /// processor has, the variants taken in turn round after round (so a change in the
    /// machine's load falls on all of them): `min_rounds` rounds, and more while the probe has
    /// taken less than `budget_s` (a small model's steps are short, and a shared machine's
    /// noise is not), at most [`MAX_ROUNDS`]. Chooses the shortest time; of equal times, the
    /// widest. The scalar reference is not a candidate.
    pub fn probe(
        min_rounds: usize,
        budget_s: f64,
        mut step: impl FnMut(InstructionSet),
    ) -> LaneChoice {
        let candidates: Vec<InstructionSet> = InstructionSet::available()
            .iter()
            .copied()
            .filter(|&isa| isa != InstructionSet::Scalar)
            .collect();
        let mut best = vec![f64::INFINITY; candidates.len()];
        let began = Instant::now();
        let mut rounds = 0;
        while rounds < MAX_ROUNDS
            && (rounds < min_rounds || began.elapsed().as_secs_f64() < budget_s)
        {
            for (&isa, best) in candidates.iter().zip(&mut best) {
                let start = Instant::now();
                step(isa);
                *best = best.min(start.elapsed().as_secs_f64());
            }
            rounds += 1;
        }
        let fastest = (0..candidates.len())
            .min_by(|&a, &b| best[a].total_cmp(&best[b]).then(a.cmp(&b)))
            .expect("the baseline is always a candidate");
        LaneChoice {
            chosen: candidates[fastest],
            step_s: candidates.into_iter().zip(best).collect(),
            rounds,
        }
    }

    /// One line saying what the probe found. For a stage's timed notes, not its notes: the notes
    /// are part of a reproducible run's bytes, and the times (and so at times the choice) vary.
    pub fn note(&self) -> String {
        let times: Vec<String> = self
            .step_s
            .iter()
            .map(|(isa, s)| format!("{isa:?} {:.3} ms", s * 1e3))
            .collect();
        format!(
            "lanes {:?}, the fastest in a timed probe at model build (shortest of {} steps each: {}; every variant gives the same bits)",
            self.chosen,
            self.rounds,
            times.join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_probe_chooses_the_variant_that_took_least_time() {
        let candidates: Vec<InstructionSet> = InstructionSet::available()
            .iter()
            .copied()
            .filter(|&isa| isa != InstructionSet::Scalar)
            .collect();
        // The last candidate (the baseline) is made the fastest by making the others sleep.
        let fastest = *candidates.last().expect("the baseline");
        let choice = LaneChoice::probe(2, 0.0, |isa| {
            if isa != fastest {
                std::thread::sleep(std::time::Duration::from_millis(3));
            }
        });
        assert_eq!(choice.chosen, InstructionSet::Baseline);
        assert_eq!(choice.step_s.len(), candidates.len());
        assert_eq!(choice.rounds, 2);
        for (isa, s) in &choice.step_s {
            if *isa != fastest {
                assert!(*s >= 3e-3, "{isa:?} took {s} s");
            }
        }
        assert!(choice.note().contains("lanes Baseline"));
    }
}
