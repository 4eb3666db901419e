"""The main job, end to end on short GA runs: traces, models, plots, recording, table."""

from __future__ import annotations

from rerun.chunk import RrdReader

from pamarm import trace
from pamarm.demo import run_demo
from pamarm.identification import load_model_file


def test_demo_writes_everything_and_says_it_overwrites(tmp_path, capsys):
    out = tmp_path / "demo"
    rows = run_demo(out, quiet=True, generations=3)
    assert len(rows) == 4 and {r["model"] for r in rows} == {"MLP-NARX", "fuzzy-NARX NARX11"}
    assert len(trace.read(out / "train.mcap")) == 28_000 and len(trace.read(out / "test.mcap")) == 10_000
    for joint in (1, 2):
        assert load_model_file(out / f"mlp_narx_q{joint}.json").metadata["output"] == f"q{joint}"
        assert load_model_file(out / f"fuzzy_narx_q{joint}.json").structure == "narx11"
        for name in (f"mlp_narx_q{joint}_validation.png", f"fuzzy_narx_q{joint}_validation.png",
                     f"fuzzy_narx_q{joint}_fitness.png"):
            assert (out / name).read_bytes()[:4] == b"\x89PNG"
    names = RrdReader(out / "demo.rrd").store().schema().column_names()
    assert "/signals/angle/q1_model_mlp_narx_q1:Scalars:scalars" in names
    table = capsys.readouterr().out
    assert "| MLP-NARX | 1 |" in table and "paper fit 64.78 %" in table
    run_demo(out, quiet=False, generations=2)
    assert "recomputed and overwritten (nothing is reused)" in capsys.readouterr().err
