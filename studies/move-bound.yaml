# Issue 20: the sequencer's bound on phase moves per sequence (sequencer.max_moves, ASSUMED 12: the paper names
# none, and its sequences end only when a slide completes). On the paper's regions 98-100 % of Exp. 2 sequences
# and 74 % of Exp. 1 `detector` sequences reached the bound in the 100-trial reproduction at 038a3f3
# (docs/results/fidelity-friction/trials.csv, reason "bound"), so the bound may carry those rates. Varied here by
# a factor of 5 and 20, nothing else changed; committed before its run.
- {}
- {sequencer.max_moves: 60}
- {sequencer.max_moves: 240}
