"""The README's "Use as an oracle" section against the code: its key tables, example mismatch table,
exit codes and what it says about discrepancies and regenerated golden files."""

from __future__ import annotations

import numpy as np
import pytest

from dove_ref import oracle
from tests.oracle_helpers import flat_oracle_doc, oracle_doc, small_case


# --- documentation ----------------------------------------------------------------------------------------
def test_doc_mirrors_every_case_and_output_key():
    doc = oracle_doc()
    missing = [key for key in (*oracle.CASE_KEYS, *oracle.OUTPUT_KEYS) if f"`{key}`" not in doc]
    assert not missing, f"the README does not document {missing}"
    rows = [line for line in (oracle.key_table(oracle.CASE_KEYS) + "\n" + oracle.key_table(oracle.OUTPUT_KEYS))
            .splitlines()[2:] if line.startswith("| `")]
    stale = [row for row in rows if row not in doc]
    assert not stale, "the README's key tables differ from `python -m dove_ref.oracle keys`:\n" + "\n".join(stale)
    assert f"format_version = {oracle.FORMAT_VERSION}" in doc
    for phrase in ("sqrt(var + eps_sigma)", "in_std", "tanh", "gamma^T", "python -m dove_ref.oracle golden"):
        assert phrase in doc


def test_doc_example_table_is_what_compare_prints():
    """The README's example mismatch, rebuilt as its text describes, prints exactly the README's lines."""
    expected = oracle.evaluate(oracle.random_case(0))
    actual = dict(expected)
    actual["dJ/policy/W0"] = expected["dJ/policy/W0"].copy()
    actual["dJ/policy/W0"][1, 3] *= 1.01
    actual["dJ/s0"] = expected["dJ/s0"].copy()
    actual["dJ/s0"][2, 0] += 3e-9 * np.abs(expected["dJ/s0"]).max()
    del actual["J"]
    actual["eta"], actual["mu"] = expected["eta"].T, expected["mu"].astype(np.float32)
    with pytest.raises(AssertionError) as info:
        oracle.compare(expected, actual)
    lines = str(info.value).splitlines()
    assert lines[0].startswith(f"oracle mismatch: 5 of {len(expected)} keys differ")
    doc = oracle_doc()
    absent = [line for line in lines if line and f"    {line}\n" not in doc]
    assert not absent, f"the README's example table is stale: {absent}"


def test_doc_describes_discrepancies_and_format_table_as_they_are():
    expected = oracle.evaluate(small_case(0))
    actual = {**{k: v for k, v in expected.items() if k != "J"}, "mu": expected["mu"][:1],
              "eta": expected["eta"] * 1.5}
    rows = oracle.discrepancies(expected, actual)
    assert "J" not in rows and "mu" not in rows and rows["eta"].max_rel == pytest.approx(0.5)
    doc = flat_oracle_doc()
    assert "missing keys and shape or dtype mismatches have no row" in doc
    snippet = "print(oracle.format_table(list(oracle.discrepancies(expected, actual).values())))"
    assert f"`{snippet}`" in doc
    table = oracle.format_table(list(rows.values()))
    assert isinstance(table, str) and table.splitlines()[0].startswith("key") and "eta" in table


def test_doc_states_the_cli_exit_codes():
    doc = flat_oracle_doc()
    assert "exits 1 if anything differs" in doc and "exits 1 if any file fails" in doc
    assert "Both exit 2" in doc and "holds no `expected/*` keys" in doc


def test_doc_says_regenerated_golden_files_are_byte_identical_only_where_they_were_made():
    doc = flat_oracle_doc()  # another BLAS changes last bits (the golden test's warning): not a reason to commit
    assert "byte-identical on the machine that made them" in doc and "within `verify`'s default `--rtol 1e-13`" in doc
    assert "do not commit regenerated files unless the mathematics changed" in doc
