"""The benchmarks' machinery (issue 10): scripts/bench_sim.py and scripts/bench_trial.py are thin mains over it."""
