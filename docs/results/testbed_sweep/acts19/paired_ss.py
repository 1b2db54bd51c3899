"""Pool the scheduled-sampling row's E1 scores with the eighteenth session's study rows on the same banks, so that
evaluate.py --mode e1 gives paired differences (cab_ss/full minus each) under one bootstrap.
The study's score files: docs/results/testbed/e1/scores_<split>.jsonl.gz (cab/full, cab_when/full) and the study's
e1_position0 files (cab/full read at chunk position 0, renamed cab_p0/full).
usage: python paired_ss.py CAB_SS_E1_DIR STUDY_E1_DIR STUDY_E1_POSITION0_DIR OUT_DIR
then:  evaluate.py --mode e1 --dev_scores OUT_DIR/scores_dev.jsonl --test_scores OUT_DIR/scores_test.jsonl
       --calibrate_by f1 --bootstrap 2000 --seed 0 --out OUT_DIR/e1"""
import gzip
import json
import sys
from pathlib import Path


def lines(folder: Path, split: str) -> list[str]:
    plain = folder / f"scores_{split}.jsonl"
    return list(open(plain) if plain.exists() else gzip.open(f"{plain}.gz", "rt"))


ss, study, position0, out = (Path(a) for a in sys.argv[1:5])
out.mkdir(parents=True, exist_ok=True)
for split in ("dev", "test"):
    rows = [x for x in lines(ss, split) if json.loads(x)["method"] == "cab_ss/full"]
    rows += [x for x in lines(study, split) if json.loads(x)["method"] in ("cab/full", "cab_when/full")]
    rows += [x.replace('"cab/full"', '"cab_p0/full"') for x in lines(position0, split)
             if json.loads(x)["method"] == "cab/full"]
    (out / f"scores_{split}.jsonl").write_text("".join(rows))
    print(split, len(rows))
