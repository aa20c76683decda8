"""The README says what the code does: its Config table, quick start and module map are checked here."""

import dataclasses
import re
from pathlib import Path

import numpy as np

from dove_ref.config import Config, field_docs
from tests.run_helpers import TINY

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_the_config_table_lists_every_field_with_its_default_and_docstring():
    docs = field_docs()
    for field in dataclasses.fields(Config):
        row = f"| `{field.name}` | `{getattr(Config(), field.name)}` | {docs[field.name]} |"
        assert row in README, f"README's Config table is stale for {field.name}: regenerate it"


def test_the_quick_start_is_the_two_documented_commands():
    block = re.search(r"## Quick start\s+```bash\n(.*?)```", README, re.S).group(1).strip().splitlines()
    assert block == ['pip install -e . && python examples/sparse_pendulum.py', 'pip install -e ".[test]" && pytest']


def test_every_module_in_the_map_exists():
    root = Path(__file__).resolve().parents[1]
    for name in re.findall(r"`(dove_ref/\w+\.py)`", README):
        assert (root / name).exists(), name


def test_the_library_example_runs_as_written(capsys):
    """The README's Python example, with a tiny Config in place of Config(seed=0) so that it runs in a second."""
    block = re.search(r"In Python, on any gymnasium env.*?```python\n(.*?)```", README, re.S).group(1)
    assert "Config(seed=0)" in block
    namespace: dict = {"TINY": TINY}
    exec(block.replace("Config(seed=0)", "Config(seed=0, **TINY)"), namespace)
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == ["1", "2", "3"]
    action = namespace["action"]
    assert action.dtype == np.float64 and action.shape == namespace["env"].action_space.shape
