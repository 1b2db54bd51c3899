"""Pool lever rows' E1 score files of the same banks into one per split, in the order given, so that evaluate.py
--mode e1 gives paired differences (the first row minus each other) under one bootstrap. A row NAME is
``LEVERS/e1_NAME/scores_<split>.jsonl``'s ``NAME/full``; ``NAME/readout`` picks another readout of that file.
usage: python paired.py LEVERS OUT_DIR fs20 frames2"""
import json
import sys
from pathlib import Path

levers, out, names = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3:]
out.mkdir(parents=True, exist_ok=True)
for split in ('dev', 'test'):
    rows = []
    for name in names:
        row, _, readout = name.partition('/')
        method = f'{row}/{readout or "full"}'
        picked = [line for line in open(levers / f'e1_{row}' / f'scores_{split}.jsonl')
                  if json.loads(line)['method'] == method]
        if not picked:
            raise SystemExit(f'{levers}/e1_{row}/scores_{split}.jsonl: no {method} scores')
        rows += picked
    (out / f'scores_{split}.jsonl').write_text(''.join(rows))
    print(split, len(rows))
