"""``e2_metrics``: E2 entries, their CIs and the When x How table."""

from __future__ import annotations

import numpy as np
import pytest

from prismatic_cab.eval.closed_loop.e2_metrics import summarize_e2


def e2_records(export, switching, rng, n=30, p_first=0.8, p_second=0.5, jitter=10):
    out = []
    for i in range(n):
        if i % 3 == 0:
            ok = bool(rng.random() < 0.6)
            out.append({"export": export, "switching": switching, "tasks": ["mine:stone"], "seed": i,
                        "first_success": [100 if ok else None], "switch_step": None, "success": ok})
            continue
        first = 200 if rng.random() < p_first else None
        second = 500 if first is not None and rng.random() < p_second else None
        switch = None if switching == "fs" or first is None else first + int(rng.integers(-jitter, jitter + 1))
        out.append({"export": export, "switching": switching, "tasks": ["mine:stone", "craft:furnace"], "seed": i,
                    "first_success": [first, second], "switch_step": switch, "success": second is not None,
                    "t_star": first})
    return out


def test_summarize_e2_entries_cis_and_when_x_how_table():
    rng = np.random.default_rng(0)
    eps = (e2_records("cab_off", "fs", rng) + e2_records("cab_off", "cd", rng)
           + e2_records("cab_on", "fs", rng) + e2_records("cab_on", "cd", rng, p_second=0.9))
    res = summarize_e2(eps, bootstrap=300, seed=0, how={"cab_off": False, "cab_on": True})
    entries = {(e["export"], e["switching"]): e for e in res["entries"]}
    assert list(entries) == [("cab_off", "fs"), ("cab_off", "cd"), ("cab_on", "fs"), ("cab_on", "cd")]
    fs, cd = entries[("cab_off", "fs")], entries[("cab_off", "cd")]
    assert fs["overrun"] == 1.0 and fs["hit"] == 0.0  # FS never triggers: all overrun
    assert cd["hit"] == 1.0 and cd["premature"] == 0.0  # within +-10 of t*
    for e in res["entries"]:
        assert e["n_episodes"] == 30 and e["n_single"] == 10 and e["n_composite"] == 20
        assert e["sr2_given_1"] == pytest.approx(
            sum(r["first_success"][1] is not None for r in eps if r["export"] == e["export"]
                and r["switching"] == e["switching"] and len(r["tasks"]) == 2 and r["first_success"][0] is not None)
            / e["n_first_done"])
        assert e["n_timed"] == e["n_first_done"]   # here the offline t* is the closed-loop one
        for m in ("single_sr", "composite_sr", "sr2_given_1"):
            lo, hi = e["ci"][m]
            assert 0.0 <= lo <= e[m] + 1e-9 and e[m] - 1e-9 <= hi <= 1.0
    table = res["table_md"]
    assert "When (Switching) x How (Conditioning)" in table
    rows = [line for line in table.splitlines() if line.startswith("| FS |") or line.startswith("| CD |")]
    assert [r.split("|")[1:3] for r in rows] == [[" FS ", " OFF "], [" FS ", " ON "], [" CD ", " OFF "],
                                                [" CD ", " ON "]]
    only_on = summarize_e2([r for r in eps if r["export"] == "cab_on"], bootstrap=50, how={"cab_on": True})
    assert "When (Switching)" not in only_on["table_md"]
    # two How-OFF exports: a When x How row could not say whose it is, so that table is left out
    other = [{**r, "export": "hazard"} for r in eps if r["export"] == "cab_off"]
    mixed = summarize_e2(eps + other, bootstrap=50, how={"cab_off": False, "cab_on": True, "hazard": False})
    assert "When (Switching)" not in mixed["table_md"] and "| hazard | FS | OFF |" in mixed["table_md"]


def test_summarize_e2_single_only_run_has_undefined_composite_rates():
    recs = [{"export": "x", "switching": "off", "tasks": ["mine:stone"], "first_success": [5], "switch_step": None,
             "success": True}] * 4
    e = summarize_e2(recs, bootstrap=20)["entries"][0]
    assert e["single_sr"] == 1.0 and e["composite_sr"] is None and e["ci"]["composite_sr"] == [None, None]
    assert "n/a" in summarize_e2(recs, bootstrap=20)["table_md"]
