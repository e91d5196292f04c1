#!/bin/bash
# Issue 9 §3 at session 5's code: the nine-pose grid, learning 60 trials, no learning 30 (the issue's minimum).
cd /work/repro5 && . .venv/bin/activate
set -x
date -u
git log --oneline | head -1
cardswipe sweep --exp 2 --condition top-down --condition bottom-up \
  --points studies/reader-poses.yaml --scenario scenarios/narrow-anchors.yaml \
  --trials 60 --workers 2 --out runs/grid5-learning
date -u
mkdir -p runs/grid5-nolearning && cp -r runs/grid5-learning/detectors runs/grid5-nolearning/
cardswipe sweep --exp 2 --condition top-down-no-learning --condition bottom-up-no-learning \
  --points studies/reader-poses.yaml --scenario scenarios/narrow-anchors.yaml \
  --trials 30 --workers 2 --out runs/grid5-nolearning
date -u
