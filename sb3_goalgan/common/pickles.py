"""What a pickle-based file would import if it were loaded, read without loading it: a check before trusting a file
from someone else (the README's "Which files are safe to take from others").

A pickle builds objects by calling the functions and classes it names (its *globals*): a file naming ``os.system``,
``builtins.exec`` or ``subprocess.Popen`` runs code when loaded. :func:`file_globals` lists every global of a file
with :mod:`pickletools` (a disassembler: nothing is imported or called): of SB3 model zips (the cloudpickled
entries of ``data``, and every ``.pth`` / ``.pt`` member), torch files (``.pt``: their ``data.pkl``), and plain
pickles (replay buffers, VecNormalize statistics). ``python -m sb3_goalgan.common.pickles FILE...`` prints them and
marks those outside the libraries such files normally hold; exit status 1 if any is marked.

A clean listing is evidence, not proof: a pickle may call an expected global with unexpected arguments. Only files
from people you trust should be loaded by pickle at all.
"""

from __future__ import annotations

import argparse
import base64
import json
import pickletools
import sys
import zipfile
from collections.abc import Sequence

#: Modules whose globals the package's and SB3's own files hold (models, buffers, spaces, arrays, tensors).
EXPECTED_MODULES = ("numpy", "torch", "collections", "stable_baselines3", "sb3_contrib", "sb3_goalgan", "gymnasium",
                    "gymnasium_robotics", "copyreg", "_codecs", "builtins", "cloudpickle", "types", "functools")
#: Globals of expected modules that run code or reach the system when called.
DANGEROUS = {"builtins.eval", "builtins.exec", "builtins.compile", "builtins.open", "builtins.__import__",
             "builtins.getattr", "builtins.setattr", "builtins.delattr", "builtins.globals", "builtins.vars",
             "builtins.breakpoint", "builtins.input", "functools.partial", "types.FunctionType", "types.CodeType",
             "cloudpickle.cloudpickle._make_function", "cloudpickle.cloudpickle._builtin_type",
             "cloudpickle.cloudpickle.subimport", "torch.load", "numpy.load", "torch.hub.load"}

_STRING_OPS = {"SHORT_BINUNICODE", "BINUNICODE", "BINUNICODE8", "UNICODE", "SHORT_BINSTRING", "BINSTRING", "STRING"}


class PickleInspectionError(ValueError):
    """A file that is not a pickle, torch file or SB3 zip, or cannot be disassembled: the message names it."""


def pickle_globals(data: bytes) -> list[str]:
    """The ``module.name`` of every global the pickle ``data`` would import, in order (``"?"`` where the name is not
    a plain string: a pickle built to hide what it imports)."""
    found: list[str] = []
    # What the top of the stack holds after each operation, as far as it is a known string (else None): the pickler
    # writes a global as its two name strings (or memo references to them) right before STACK_GLOBAL.
    pushed: list[object] = []
    memo: dict[int, object] = {}
    for opcode, arg, _ in pickletools.genops(data):
        name = opcode.name
        if name in ("GLOBAL", "INST"):
            module, _, attr = str(arg).partition(" ")
            found.append(f"{module}.{attr}")
            pushed.append(None)
        elif name == "STACK_GLOBAL":
            module, attr = (pushed[-2], pushed[-1]) if len(pushed) >= 2 else (None, None)
            found.append(f"{module}.{attr}" if isinstance(module, str) and isinstance(attr, str) else "?")
            pushed.append(None)
        elif name in _STRING_OPS:
            pushed.append(arg.decode("latin-1") if isinstance(arg, bytes) else arg)
        elif name == "MEMOIZE":
            memo[len(memo)] = pushed[-1] if pushed else None
        elif name in ("PUT", "BINPUT", "LONG_BINPUT"):
            memo[int(arg)] = pushed[-1] if pushed else None
        elif name in ("GET", "BINGET", "LONG_BINGET"):
            pushed.append(memo.get(int(arg)))
        elif name not in ("FRAME", "PROTO", "STOP"):
            # Any other operation breaks the chain: a STACK_GLOBAL right after it is reported as "?".
            pushed.append(None)
    return found


def _torch_file_globals(archive: zipfile.ZipFile, prefix: str = "") -> dict[str, list[str]]:
    """Globals of the ``data.pkl`` records of a torch zip file (or of such files nested in ``archive``)."""
    return {f"{prefix}{name}": pickle_globals(archive.read(name)) for name in archive.namelist()
            if name.endswith("data.pkl")}


def file_globals(path: str) -> dict[str, list[str]]:
    """Per pickle inside ``path`` (``"<path>"`` for a plain pickle, ``"<path>:<member>"`` otherwise): its globals.

    :raises PickleInspectionError: neither a zip (SB3 model, torch file) nor a pickle that disassembles
    """
    out: dict[str, list[str]] = {}
    try:
        if zipfile.is_zipfile(path):
            with zipfile.ZipFile(path) as archive:
                names = archive.namelist()
                if "data" in names:  # an SB3 model zip: JSON with cloudpickled entries, torch files as members
                    data = json.loads(archive.read("data"))
                    for key, value in data.items():
                        if isinstance(value, dict) and ":serialized:" in value:
                            out[f"{path}:data[{key}]"] = pickle_globals(base64.b64decode(value[":serialized:"]))
                    for name in names:
                        if name.endswith((".pth", ".pt")):
                            with archive.open(name) as member, zipfile.ZipFile(member) as inner:
                                out.update(_torch_file_globals(inner, f"{path}:{name}:"))
                else:  # a torch file
                    out.update(_torch_file_globals(archive, f"{path}:"))
        else:
            with open(path, "rb") as f:
                out[path] = pickle_globals(f.read())
    except (ValueError, zipfile.BadZipFile, KeyError, UnicodeDecodeError, EOFError) as exc:
        raise PickleInspectionError(f"{path}: not a pickle, torch file or SB3 zip that can be read ({exc})") from exc
    return out


def suspicious(name: str) -> bool:
    """Whether a global is outside :data:`EXPECTED_MODULES`, or one of their :data:`DANGEROUS` ones."""
    return name in DANGEROUS or name == "?" or name.split(".")[0] not in EXPECTED_MODULES


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("files", nargs="+")
    args = parser.parse_args(argv)
    flagged = 0
    for path in args.files:
        try:
            parts = file_globals(path)
        except (PickleInspectionError, OSError) as exc:
            print(f"{exc}", file=sys.stderr)
            flagged += 1
            continue
        for part, names in parts.items():
            marked = sorted({n for n in names if suspicious(n)})
            flagged += bool(marked)
            print(f"{part}: {len(set(names))} globals" + (f"; NOT EXPECTED: {', '.join(marked)}" if marked else ""))
    return 1 if flagged else 0


if __name__ == "__main__":
    sys.exit(main())
