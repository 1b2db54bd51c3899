#!/bin/bash
# copy the seventeenth session's raw files into the repo (idempotent)
L=/work/exp/s17/levers; D=/work/main/docs/results/testbed_sweep/acts17
for r in frames2 fs20 fs20neg8 fs40 "$@"; do
  [ -f $L/e1_$r/results.json ] && { cp $L/e1_$r/results.json $D/e1_${r}_results.json; cp $L/e1_$r/table.md $D/e1_${r}_table.md
    for s in dev test; do gzip -c $L/e1_$r/scores_$s.jsonl > $D/e1_${r}_scores_$s.jsonl.gz; done; }
  [ -f $L/train_$r/metrics.jsonl ] && cp $L/train_$r/metrics.jsonl $D/train_${r}_metrics.jsonl
  [ -f $L/${r}_regions_test.jsonl ] && cp $L/${r}_regions_test.jsonl $D/
  [ -f $L/sr_$r/results.json ] && { cp $L/sr_$r/episodes.jsonl $D/sr_${r}_episodes.jsonl; cp $L/sr_$r/table.md $D/sr_${r}_table.md; }
done
for r in $L/e1r_*; do [ -f $r/results.json ] && { n=$(basename $r); cp $r/table.md $D/${n}_table.md; cp $r/results.json $D/${n}_results.json; }; done
for p in $L/paired_*; do [ -d $p/e1 ] && { n=$(basename $p); cp $p/e1/table.md $D/${n}_e1_table.md; cp $p/e1/results.json $D/${n}_e1_results.json; }; done
cp $L/timeline.txt $D/levers_timeline.txt
for s in dev test; do head -1 $L/bank_$s.log > $D/bank_${s}_summary.json; done
cp /work/exp/s17/study/data/shards/manifest.json $D/shards_ctx21_manifest.json 2>/dev/null
python3 -c "
import json; m=json.load(open('$L/shards_neg/manifest.json')); [m.pop(k,None) for k in ('events','splits','shards')]; json.dump(m, open('$D/shards_neg_manifest_summary.json','w'), indent=1)"
ls $D | wc -l; du -sh $D
