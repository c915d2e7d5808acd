"""`pytest --cpu-times FILE` (tests/conftest.py) and benchmarks/suite_cpu.py, which sums it per file."""

import json
import subprocess
import sys

from conftest import ROOT

SUMMARY = ROOT / "benchmarks" / "suite_cpu.py"


def test_each_test_appends_its_cpu_line_and_the_summary_sums_them_per_file(tmp_path):
    out = tmp_path / "cpu.jsonl"
    wanted = ["tests/test_farm.py::test_split_covers_every_camera_once", "tests/test_plots.py::test_backend_is_agg"]
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *wanted,
                           "--cpu-times", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert [r["test"] for r in rows] == wanted
    assert all(r["self"] >= 0 and r["children"] >= 0 and r["wall"] > 0 for r in rows)

    lines = [{"test": "tests/a.py::x", "worker": "gw0", "self": 1.5, "children": 2.0, "wall": 4.0},
             {"test": "tests/a.py::y", "worker": "gw1", "self": 0.5, "children": 0.0, "wall": 1.0},
             {"test": "tests/b.py::z", "worker": "gw0", "self": 10.0, "children": 0.0, "wall": 11.0}]
    mine = tmp_path / "mine.jsonl"
    mine.write_text("".join(json.dumps(r) + "\n" for r in lines))
    text = subprocess.run([sys.executable, str(SUMMARY), str(mine)], capture_output=True, text=True,
                          timeout=60, check=True).stdout
    assert "3 tests: 14.0 CPU s (12.0 in the workers, 2.0 in their children)" in text
    assert "at least 7.0 s of wall time" in text
    files = [line.split() for line in text.splitlines() if line.rstrip().endswith((" tests/a.py", " tests/b.py"))]
    assert [(f[-1], f[0], f[-2]) for f in files] == [("tests/b.py", "10.0", "1"), ("tests/a.py", "4.0", "2")]


def test_a_file_that_is_not_cpu_lines_gets_one_line(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"test": "x", "self": 1}\n')
    done = subprocess.run([sys.executable, str(SUMMARY), str(bad)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and done.stderr.strip().count("\n") == 0 and "line 1" in done.stderr, done.stderr
    done = subprocess.run([sys.executable, str(SUMMARY), str(tmp_path / "missing")], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 1 and "cannot read" in done.stderr, done.stderr


def test_the_summary_piped_into_head_ends_without_a_traceback(tmp_path):
    rows = tmp_path / "rows.jsonl"
    rows.write_text("".join(json.dumps({"test": f"tests/f{k}.py::t", "worker": "gw0", "self": 1.0, "children": 0.0,
                                        "wall": 1.0}) + "\n" for k in range(5000)))
    proc = subprocess.Popen([sys.executable, str(SUMMARY), str(rows), "--top", "5000"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    first = proc.stdout.readline()       # `| head -1`: one line read, then the pipe is closed
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0 and first.startswith(b"5000 tests"), err
    assert "Traceback" not in err, err
