"""The benchmarks run, measure every row and render their tables (no timing is asserted)."""

from __future__ import annotations

import json

import pytest

from bakery.bench import cubemap as bench_cubemap
from bakery.bench import normals as bench_normals
from bakery.ops.normals import KERNELS


def test_normals_benchmark_runs(tmp_path):
    result = bench_normals.run(sizes=(64,), repeat=1)
    kernels = {r["kernel"] for r in result["rows"]}
    assert set(KERNELS) <= kernels and "numpy reference" in kernels
    depths = {r["depth"] for r in result["rows"]}
    assert depths == {"uint8", "uint16", "float"}
    assert any(r["presmooth"] > 0 for r in result["rows"])
    assert result["end_to_end"]["io_floor_s"] > 0
    assert result["end_to_end"]["command_s"] > 0 and result["end_to_end"]["script_command_s"] > 0
    float_central = next(r for r in result["rows"]
                         if r["kernel"] == "central4" and r["depth"] == "float")
    assert float_central["mean_deg"] < 0.5  # the analytic field is really the reference
    table = bench_normals.render(result)
    assert "central4" in table and "end to end" in table
    bench_normals.write_json(result, tmp_path / "n.json")
    assert json.loads((tmp_path / "n.json").read_text())["rows"]


def test_cubemap_benchmark_runs(tmp_path):
    pytest.importorskip("py360convert")
    result = bench_cubemap.run(sizes=(8,), repeat=1, source=(64, 128))
    tools = {r["tool"] for r in result["rows"]}
    assert tools == {"bakery", "py360convert e2c"}
    filters = {r["filter"] for r in result["rows"] if r["tool"] == "bakery"}
    assert filters == {"bilinear", "supersample", "area"}
    assert all(r["smooth_rms"] < 0.05 for r in result["rows"])
    assert "py360convert" in bench_cubemap.render(result)


def test_bench_cli(run_cli, tmp_path):
    res = run_cli("bench", "normals", "--sizes", "32", "--repeat", "1", "--json",
                  tmp_path / "b.json")
    assert res.code == 0, res.err
    assert "numpy reference" in res.out
    assert run_cli("bench", "normals", "--sizes", "8").code == 2


def test_mesh_benchmark_runs():
    from bakery.bench import mesh as bench_mesh

    result = bench_mesh.run(size=64, repeat=1, sphere=(32, 16))
    assert result["bake"]["mean_deg"] < 1.0
    assert result["unwrap"] and all(u["bare_xatlas_s"] > 0 for u in result["unwrap"])
    assert "unwrap" in bench_mesh.render(result)


def test_tangents_benchmark_runs():
    from bakery.bench import tangents as bench_tangents

    result = bench_tangents.run(repeat=1, size=32, sphere=(16, 8))
    assert result["frames"]["ratio"] > 0 and result["frames"]["vs_previous_max_deg"] < 1.0
    assert len(result["agreement"]["meshes"]) >= 3
    assert result["fresh"]["wall_s"] > 0 and "frames" in result["fresh"]["parts_s"]
    assert "fresh process" in bench_tangents.render(result)


def test_containers_benchmark_runs():
    from bakery.bench import containers as bench_containers

    result = bench_containers.run(size=32)
    assert [r["format"] for r in result["normal"]][:2] == ["rgba8", "bc5"]
    assert all(r["mean_deg"] < 3 for r in result["normal"])
    assert all(r["relative_error_mean"] < 0.05 for r in result["hdr"])
    assert result["zstd"][1]["bytes"] < result["zstd"][0]["bytes"]
    assert "bc6h" in bench_containers.render(result)


def test_recipe_benchmark_runs():
    from bakery.bench import recipe as bench_recipe

    result = bench_recipe.run(repeat=1, products=200, batches=(20, 200))
    assert result["noop_run_s"] > 0 and result["direct_s"] > 0
    text = bench_recipe.render(result)
    assert "no-op run" in text and "plan of 200" in text and "ms at 20," in text


def test_ibl_benchmark_runs():
    from bakery.bench import ibl as bench_ibl

    result = bench_ibl.run(size=16, out=8, sample_counts=(64, 256))
    assert result["reference_s"] > 0 and len(result["rows"]) == 2
    assert result["rows"][1]["worst_rms"] < 0.2
    assert "x faster" in bench_ibl.render(result)


def test_cubemap_vs_cmft_skips_cleanly_without_cmft(monkeypatch, run_cli):
    import shutil

    from bakery.bench import cubemap as bench_cubemap

    if shutil.which("cmft") is None:
        monkeypatch.delenv("BAKERY_CMFT", raising=False)
        assert "skipped" in bench_cubemap.vs_cmft(None)
        res = run_cli("bench", "cubemap", "--vs-cmft")
        assert res.code == 0 and "skipped" in res.out
    timed = bench_cubemap._timed_command(["true"])
    assert timed["wall_s"] >= 0


def test_batch_benchmark_runs():
    from bakery.bench import batch as bench_batch

    result = bench_batch.run(products=3, size=16, scale=0)
    cases = [r["case"] for r in result["rows"]]
    assert "cache hit, fresh clone" in cases and "local -j2" in cases
    assert all(r["identical"] for r in result["rows"])
    assert "cache hit / no-op run" in bench_batch.render(result)


def test_transfer_benchmark_runs(monkeypatch):
    pytest.importorskip("embreex")
    from bakery.bench import transfer as bench_transfer

    monkeypatch.setenv("BAKERY_BPY_PYTHON", "/nonexistent/python")   # the Cycles row skips
    result = bench_transfer.run(size=32, level=3, ao_rays=2, samples_size=16, repeat=1,
                                parts_size=32, parts_level=2)
    assert result["bakery_rays"] > 0 and result["cycles"] is None
    bare = result["bare_embreex"]
    assert bare["rays"] > 0 and bare["rays_per_second"] > 0
    text = bench_transfer.render(result)
    assert "Cycles   skipped" in text
    assert "per core" in text and "bare embreex's" in text
    rows = result["supersampling"]["rows"]
    assert [r["samples"] for r in rows] == [1, 4, 16] and rows[0]["ratio"] == 1.0
    assert "--samples 16" in text and "chart-edge error" in text
    # the multi-part section: the groups bake each part as it bakes alone, no matching
    # lets the nested parts steal each other's rays
    mp = result["multipart"]
    assert mp["parts"] == 3 and mp["match_s"] > 0 and mp["cpu_ratio"] > 0
    assert mp["match_vs_isolated"]["mean_deg"] < 0.1
    assert mp["none_vs_isolated"]["over_1deg"] > 0.05
    assert mp["cycles"] is None and "--match suffix" in text and "the steal" in text


def test_memory_benchmark_runs():
    from bakery.bench import memory as bench_memory

    result = bench_memory.run(sizes=(64,))
    assert {r["bake"] for r in result["rows"]} == {"normal", "cubemap", "object-space",
                                                   "transfer"}
    assert all(r["peak_mib"] > result["floor_mib"] for r in result["rows"])
    assert "bytes/texel" in bench_memory.render(result)


def test_ibl_vs_cmft_skips_cleanly_without_cmft_and_runs_with_a_stand_in(monkeypatch, tmp_path):
    from bakery.bench import ibl as bench_ibl

    monkeypatch.delenv("BAKERY_CMFT", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    assert "skipped" in bench_ibl.render_vs_cmft(bench_ibl.vs_cmft(None))
    # any program stands in for cmft: the job, the ratios and the check's share are made
    result = bench_ibl.vs_cmft("/bin/true", size=8, out=4, samples=16, repeat=1)
    assert result["check_share"] > 0 and len(result["check_errors"]) == 3
    assert result["runs"]["bakery"]["peak_mib"] >= result["runs"]["bakery floor"]["peak_mib"] - 5
    text = bench_ibl.render_vs_cmft(result)
    assert "of the filter" in text and "aims:" in text


def test_ibl_sheen_benchmark_runs():
    from bakery.bench import ibl as bench_ibl

    result = bench_ibl.sheen(size=8, out=4, samples=16, table=4, table_samples=16, repeat=1,
                             quadrature_steps=40)
    assert result["mips"] and result["table_spots"] == 16
    assert "charlie table" in bench_ibl.render_sheen(result)


def test_mips_benchmark_runs(run_cli, tmp_path):
    from bakery.bench import mips as bench_mips

    result = bench_mips.run(size=16, repeat=1)
    rows = result["rows"]
    assert {(r["filter"], r["kind"]) for r in rows} == {
        (f, k) for f in bench_mips.mips.MIP_FILTERS for k in bench_mips.KINDS}
    for r in rows:              # the float32 chain agrees with the float64 reference
        assert r["max_error"] < 1e-5 and r["ratio"] > 0
        assert r.get("max_deg", 0.0) < 1e-3
    assert {r["format"] for r in result["formats"]} == set(bench_mips.BENCH_FORMATS)
    assert all(r["psnr_db"] > 15 for r in result["formats"])   # 16^2 of sines: noise-like
    assert {r["model"] for r in result["roughness"]} == {"vmf", "toksvig"}
    assert result["pack"] and all(r["max_abs_error"] < 1e-3 for r in result["pack"])
    text = bench_mips.render(result)
    assert "lanczos3" in text and "astc_4x4_srgb" in text and "toksvig" in text
    assert "I/O floor" in text
    assert run_cli("bench", "mips", "--size", "8").code == 2
