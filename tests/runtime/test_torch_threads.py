"""structuregs.threads: one torch thread by default, STRUCTUREGS_THREADS or a batch share
(STRUCTUREGS_CORES) override it, and the CLI sets it without importing torch itself."""

import subprocess
import sys

import pytest
import torch

from structuregs.errors import StructureGSError
from structuregs.threads import DEFAULT_TORCH_THREADS, set_torch_threads, torch_threads_wanted


@pytest.fixture
def restore_threads():
    before = torch.get_num_threads()
    yield
    torch.set_num_threads(before)


def test_precedence(monkeypatch):
    monkeypatch.delenv("STRUCTUREGS_THREADS", raising=False)
    monkeypatch.delenv("STRUCTUREGS_CORES", raising=False)
    assert torch_threads_wanted() == DEFAULT_TORCH_THREADS == 1
    monkeypatch.setenv("STRUCTUREGS_CORES", "3")  # a batch task's share of the machine
    assert torch_threads_wanted() == 3
    monkeypatch.setenv("STRUCTUREGS_THREADS", "2")  # the user's word wins
    assert torch_threads_wanted() == 2
    assert torch_threads_wanted(4) == 4  # an explicit argument wins over both


@pytest.mark.parametrize("value", ["0", "-1", "two", "1.5"])
def test_bad_values_name_the_variable(monkeypatch, value):
    monkeypatch.setenv("STRUCTUREGS_THREADS", value)
    with pytest.raises(StructureGSError, match="STRUCTUREGS_THREADS"):
        torch_threads_wanted()


def test_set_torch_threads(monkeypatch, restore_threads):
    monkeypatch.setenv("STRUCTUREGS_THREADS", "2")
    assert set_torch_threads() == 2 and torch.get_num_threads() == 2
    assert set_torch_threads(1) == 1 and torch.get_num_threads() == 1


def test_cli_entry_sets_threads_when_torch_loads(monkeypatch):
    """A fresh interpreter: the hook leaves torch unloaded, then sets the count on its import."""
    monkeypatch.setenv("STRUCTUREGS_THREADS", "2")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # torch would start with 1 on its own
    code = (
        "import sys; from structuregs.threads import set_torch_threads_on_import as f; f(); "
        "loaded = 'torch' in sys.modules; import torch; print(loaded, torch.get_num_threads())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300
    )
    assert out.stdout.split() == ["False", "2"]
