"""make's venv step builds the fused kernels once (``prebuild``); where they cannot be built it says why and the
venv is still made (the torch backend's code runs instead)."""

from __future__ import annotations

from minklocpp.sparse import fused_backend


def test_prebuild_reports_a_build_that_cannot_be_made(monkeypatch, capsys):
    def no_compiler():
        raise RuntimeError("no C++ compiler (g++) found")

    monkeypatch.setattr(fused_backend, "kernels", no_compiler)
    assert fused_backend.prebuild() is False
    out = capsys.readouterr().out
    assert "not built (no C++ compiler (g++) found)" in out and "torch backend" in out


def test_prebuild_reports_the_kernels_built(monkeypatch, capsys):
    monkeypatch.setattr(fused_backend, "kernels", lambda: object())
    assert fused_backend.prebuild() is True
    assert "fused CPU kernels: built" in capsys.readouterr().out
