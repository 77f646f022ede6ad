import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


@pytest.fixture
def breast_dict():
    """The thesis's Table 4.9 scene as a fresh dict (tests mutate it)."""
    return json.loads((EXAMPLES / "breast_tumour.json").read_text())
