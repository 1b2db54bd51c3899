#!/bin/bash
# after the readouts: post60 crops at 12,000 steps -- the action heads get s9k's count of action-target examples
# (12,000 x 9.0 per step against 9,000 x 11.7): does acting come back with the crops' detection gain kept?
export WT=/work/exp/wt_full4 ST=/work/exp/full4/study
while pgrep -f 'levers1[67].sh' > /dev/null; do sleep 30; done
NAME=post60s12k DATA=/work/exp/full4/levers/shards_post60 bash /work/exp/full4/run_lever14.sh --max_steps 12000
