"""Why a result's key changed since the last run (``ebdt run --explain``)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ebdt.runner.cache import (
    canonical,
)


def explain_change(previous: Mapping[str, Any] | None, current: Mapping[str, Any]) -> str:
    """Why a result's key changed since the recorded ingredients ("" if unknown or same;
    a record that is not as ebdt writes them, read from a cache folder, is said to be so)."""
    if previous is None:
        return ""
    try:
        return _reasons(previous, current)
    except (AttributeError, TypeError, ValueError):
        return "the previous run's record of this node is not readable"


def _reasons(previous: Mapping[str, Any], current: Mapping[str, Any]) -> str:
    """The reasons of ``explain_change`` (errors for a malformed ``previous``)."""
    reasons: list[str] = []
    if previous.get("format") != current.get("format"):
        reasons.append("cache format changed")
    if previous.get("node") != current.get("node"):
        reasons.append(f"node changed: {previous.get('node')} -> {current.get('node')}")
    elif previous.get("version") != current.get("version"):
        reasons.append(f"version changed: {previous.get('version')} -> {current.get('version')}")
    # The code: {qualified name: digest} of the functions, classes and constants used.
    old_code, new_code = previous.get("code"), current.get("code", {})
    if old_code is None and "sources" in previous:  # recorded by an older ebdt
        reasons.append("keys now hash the functions a node uses, not whole modules")
    elif old_code is not None and previous.get("node") == current.get("node"):

        def names(found: list[str]) -> str:
            more = f" (+{len(found) - 3} more)" if len(found) > 3 else ""
            return ", ".join(found[:3]) + more

        edited = sorted(n for n in old_code.keys() & new_code.keys() if old_code[n] != new_code[n])
        if edited:
            reasons.append(f"code of {names(edited)} changed")
        if added := sorted(new_code.keys() - old_code.keys()):
            reasons.append(f"now uses {names(added)}")
        if removed := sorted(old_code.keys() - new_code.keys()):
            reasons.append(f"no longer uses {names(removed)}")
    old_libs, new_libs = previous.get("libraries", {}), current.get("libraries", {})
    for library in sorted(old_libs.keys() | new_libs.keys()):
        if old_libs.get(library) != new_libs.get(library):
            reasons.append(f"{library} {old_libs.get(library)} -> {new_libs.get(library)}")
    old_params, new_params = previous.get("params", {}), current.get("params", {})
    changed = [
        f"{p} {_short(old_params.get(p, '(unset)'))} -> {_short(new_params.get(p, '(unset)'))}"
        for p in sorted(old_params.keys() | new_params.keys())
        if old_params.get(p, "(unset)") != new_params.get(p, "(unset)")
    ]
    if changed:
        reasons.append("params changed: " + ", ".join(changed))
    old_files, new_files = previous.get("files", {}), current.get("files", {})
    for param in sorted(old_files.keys() | new_files.keys()):
        if old_files.get(param) != new_files.get(param):
            old = {n: d for n, d in old_files.get(param, [])}
            new = {n: d for n, d in new_files.get(param, [])}
            changed_files = sorted(n for n in old.keys() | new.keys() if old.get(n) != new.get(n))
            more = len(changed_files) - 3
            shown = ", ".join(changed_files[:3]) + (f" (+{more})" if more > 0 else "")
            reasons.append(f"files of {param} changed: {shown}")
    old_inputs = {**previous.get("inputs", {}), **previous.get("mapped", {})}
    new_inputs = {**current.get("inputs", {}), **current.get("mapped", {})}
    for port in sorted(old_inputs.keys() | new_inputs.keys()):
        if old_inputs.get(port) != new_inputs.get(port):
            reasons.append(f"input {port} changed")
    return "; ".join(reasons)


def _short(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else canonical(value)
    return text if len(text) <= 40 else text[:37] + "..."
