"""Pool E1 score files of the same banks into one per split, in the order given, so that evaluate.py --mode e1 gives
paired differences (the first row minus each other) under one bootstrap. "study" is the published study's
cab_when/full; any other name is a lever row's ``e1_<name>/scores_<split>.jsonl`` (its ``<name>/full``).
usage: python paired.py OUT_DIR frames2 study s9k post60s9k"""
import gzip, json, sys
from pathlib import Path
L = Path('/work/exp/full4/levers'); S = Path('/work/main/docs/results/testbed/e1')
out, names = Path(sys.argv[1]), sys.argv[2:]
out.mkdir(parents=True, exist_ok=True)
for split in ('dev', 'test'):
    rows = []
    for n in names:
        if n == 'study':
            rows += [l for l in gzip.open(S / f'scores_{split}.jsonl.gz', 'rt')
                     if json.loads(l)['method'] == 'cab_when/full']
        else:
            rows += [l for l in open(L / f'e1_{n}' / f'scores_{split}.jsonl') if json.loads(l)['method'] == f'{n}/full']
    (out / f'scores_{split}.jsonl').write_text(''.join(rows))
    print(split, len(rows))
