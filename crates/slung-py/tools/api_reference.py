"""Writes crates/slung-py/API.md, the API reference, from the package's own docstrings
and signatures (the test suite checks the file is current):

    python crates/slung-py/tools/api_reference.py > crates/slung-py/API.md
"""

import inspect

import slung
import slung.distributed
import slung.experiments
import slung.sweeps


def doc(obj) -> str:
    return inspect.cleandoc(obj.__doc__ or "").strip()


def signature(name, obj) -> str:
    text = getattr(obj, "__text_signature__", None)
    if text:
        return f"{name}{text.replace('$module, ', '').replace('($module)', '()')}"
    try:
        return f"{name}{inspect.signature(obj)}"
    except (TypeError, ValueError):
        return name


def render() -> str:
    out = ["# slung Python API", "", "Generated from the docstrings by `tools/api_reference.py`; "
           "shapes and types are in `python/slung/_slung.pyi`.", ""]
    out += [doc(slung), ""]
    classes = [n for n in slung.__all__ if inspect.isclass(getattr(slung, n))]
    functions = [n for n in slung.__all__ if callable(getattr(slung, n)) and not inspect.isclass(getattr(slung, n))]
    constants = [n for n in slung.__all__ if not callable(getattr(slung, n))]
    if constants:
        out += ["## Constants", ""]
        for name in sorted(constants):
            out += [f"- `{name}` = `{getattr(slung, name)!r}`"]
        out += [""]
    out += ["## Functions", ""]
    for name in sorted(functions):
        f = getattr(slung, name)
        out += [f"### `{signature(name, f)}`", "", doc(f), ""]
    out += ["### `distributed.sweep(client, scenario='paper3', *, shards, out=None, threads=1, **settings)`", "",
            doc(slung.distributed.sweep), ""]
    out += ["### `distributed.bench_tasks(client, directory, *, only=(), out=None, **settings)`", "",
            doc(slung.distributed.bench_tasks), ""]
    out += ["## Experiments (`slung.experiments`)", "", doc(slung.experiments), ""]
    for name in sorted(slung.experiments.__all__):
        f = getattr(slung.experiments, name)
        out += [f"### `experiments.{signature(name, f)}`", "", doc(f), ""]
    out += ["## Classes", ""]
    for name in sorted(classes):
        c = getattr(slung, name)
        out += [f"### `{name}`", "", doc(c), ""]
        for member, value in sorted(vars(c).items()):
            if member.startswith("_"):
                continue
            text = doc(value)
            kind = "method" if callable(value) else "attribute"
            head = signature(member, value) if kind == "method" else member
            out += [f"- `{head}`" + (f": {text.splitlines()[0]}" if text else "")]
        out += [""]
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":
    print(render(), end="")
