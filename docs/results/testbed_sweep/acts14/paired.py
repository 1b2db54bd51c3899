"""Pool the study's cab_when/full scores with the lever rows' (same banks) into one score file per split, so
evaluate.py --mode e1 gives paired differences (cab_when/full minus each lever row) under the same bootstrap."""
import gzip, json, sys
from pathlib import Path
L = Path('/work/exp/full4/levers'); S = Path('/work/main/docs/results/testbed/e1'); out = L / 'paired'
out.mkdir(exist_ok=True)
levers = sys.argv[1:]
for split in ('dev', 'test'):
    rows = [l for l in gzip.open(S / f'scores_{split}.jsonl.gz', 'rt') if json.loads(l)['method'] == 'cab_when/full']
    for n in levers:
        rows += [l for l in open(L / f'e1_{n}' / f'scores_{split}.jsonl') if json.loads(l)['method'] == f'{n}/full']
    (out / f'scores_{split}.jsonl').write_text(''.join(rows))
    print(split, len(rows))
