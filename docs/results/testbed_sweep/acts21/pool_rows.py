"""Pool E1 score rows of several runs on the same banks into one pair of score files, so that evaluate.py --mode e1
calibrates and bootstraps them together (paired differences of every row against the first).
usage: python pool_rows.py OUT_DIR DIR:METHOD[=NEW_NAME] ...   (DIR holds scores_{dev,test}.jsonl[.gz])
then:  evaluate.py --mode e1 --dev_scores OUT_DIR/scores_dev.jsonl --test_scores OUT_DIR/scores_test.jsonl
       --calibrate_by f1 --bootstrap 2000 --seed 0 --out OUT_DIR/e1"""
import gzip
import json
import sys
from pathlib import Path


def lines(folder: Path, split: str) -> list[str]:
    plain = folder / f"scores_{split}.jsonl"
    return list(open(plain) if plain.exists() else gzip.open(f"{plain}.gz", "rt"))


out = Path(sys.argv[1])
out.mkdir(parents=True, exist_ok=True)
for split in ("dev", "test"):
    rows = []
    for spec in sys.argv[2:]:
        folder, _, method = spec.partition(":")
        method, _, new = method.partition("=")
        picked = [json.loads(x) for x in lines(Path(folder), split) if json.loads(x)["method"] == method]
        if not picked:
            sys.exit(f"{folder}: no {method!r} rows in its {split} scores")
        rows += [json.dumps({**r, "method": new or method}) + "\n" for r in picked]
    (out / f"scores_{split}.jsonl").write_text("".join(rows))
    print(split, len(rows))
