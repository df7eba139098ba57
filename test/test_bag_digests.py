"""The recorded data of the thesis preset's runs (config/thesis.yaml; the defaults until the feasible
gait became the default) stay bit-equal to the reference digests (taken from the code
before the structure was reworked): a change of structure must not change a number."""
import json
import sys
from pathlib import Path

import pytest
from ros_support import REPO, run_bringup

sys.path.insert(0, str(REPO / "scripts"))
from bag_digest import digests  # noqa: E402

pytestmark = pytest.mark.ros

DATA = Path(__file__).resolve().parent / "data"


@pytest.mark.slow
@pytest.mark.parametrize("cycles", [2, 10])
def test_default_run_records_the_reference_data(tmp_path, cycles):
    summary, output = run_bringup(tmp_path, f"digest{cycles}", "--composed", "--no-viz", "--cycles", str(cycles),
                                  "--walker-config", str(REPO / "config" / "thesis.yaml"))
    reference = json.loads((DATA / f"bag_digests_{cycles}_cycles.json").read_text())
    got = digests(summary["bag"])
    differing = [t for t in reference if got.get(t) != reference[t]]
    assert not differing, f"topics whose data changed: {differing}"
