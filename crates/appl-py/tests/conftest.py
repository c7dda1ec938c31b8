import os
import shutil
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def _find_appl():
    if os.environ.get("APPL_BIN"):
        return os.environ["APPL_BIN"]
    dirs = [os.environ.get("CARGO_TARGET_DIR"), REPO / "target"]
    for d in dirs:
        if d and (Path(d) / "release" / "appl").exists():
            return str(Path(d) / "release" / "appl")
    return shutil.which("appl")


@pytest.fixture(scope="session")
def appl_bin():
    """The `appl` binary to compare with (APPL_BIN, or target/release/appl)."""
    path = _find_appl()
    if path is None:
        if os.environ.get("APPL_REQUIRE_BIN") == "1":
            pytest.fail("APPL_REQUIRE_BIN=1 but no appl binary: build it (cargo build --release) or set APPL_BIN")
        pytest.skip("no appl binary (cargo build --release, or set APPL_BIN)")
    return path


@pytest.fixture(scope="session")
def disc_model(tmp_path_factory):
    """A small discrete APPLE model trained from a few oracle signals, saved in appl's format."""
    import appl

    out = tmp_path_factory.mktemp("models") / "disc"
    appl.train_apple(appl.oracle_feedback, 48, method="apple-disc", levels=3, world="barn:250", seed=1,
                     hyper={"warmup_samples": 16, "batch_size": 16, "hidden": [32]}, tier="fast", out=out)
    return out


@pytest.fixture(scope="session")
def cont_model(tmp_path_factory):
    import appl

    out = tmp_path_factory.mktemp("models") / "cont"
    appl.train_apple(appl.oracle_feedback, 48, method="apple-cont", levels="inf", world="barn:251", seed=2,
                     hyper={"warmup_samples": 16, "batch_size": 16, "hidden": [32]}, tier="fast", out=out)
    return out
