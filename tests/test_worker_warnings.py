"""The workers of --jobs show the warnings the caller shows (issue 25 item 11: numpy's RuntimeWarning
reached stderr from the workers with --jobs auto, even under -q)."""

import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = textwrap.dedent("""
    import warnings
    from sysid.parallel import ProcessMap
    from workunits import noisy

    if __name__ == "__main__":
        with ProcessMap(2) as pmap:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                assert list(pmap(noisy, range(8))) == list(range(8))
            assert list(pmap(noisy, range(4))) == list(range(4))  # shown again: the caller shows them
""")

UNITS = textwrap.dedent("""
    import time
    import warnings

    def noisy(k):
        time.sleep(0.05)  # so that the worker takes some
        warnings.warn(f"overflow {k}", RuntimeWarning)
        return k
""")


def test_workers_follow_the_callers_warning_filters(tmp_path):
    (tmp_path / "workunits.py").write_text(UNITS)
    (tmp_path / "run.py").write_text(SCRIPT)
    env = {"PYTHONPATH": f"{ROOT}:{tmp_path}", "PATH": "/usr/bin:/bin"}
    done = subprocess.run([sys.executable, str(tmp_path / "run.py")], capture_output=True, text=True, env=env,
                          timeout=300, cwd=tmp_path, check=False)
    assert done.returncode == 0, done.stderr
    shown = [ln for ln in done.stderr.splitlines() if ": RuntimeWarning: " in ln]
    # only the second map's warnings (0-3), from this process or a worker; none of the first's
    assert shown and all(any(f"overflow {k}" in ln for k in range(4)) for ln in shown), done.stderr
