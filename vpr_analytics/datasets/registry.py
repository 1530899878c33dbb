"""The dataset registry: where a dataset's images are, how to sort them, its GT rule, sources.

Entries come from the package's registry.toml, then from the files named by the
`VPR_REGISTRY` environment variable (separated by `os.pathsep`), then from `--registry`
files; a later entry of the same name replaces an earlier one. Every problem names the
file and the key (`datasets.NAME.KEY`).
"""

from __future__ import annotations

import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from ..errors import VprError
from ..paths import resource_path
from ..slug import slugify

PACKAGE_REGISTRY = resource_path("vpr_analytics.datasets", "registry.toml")
ENV_VAR = "VPR_REGISTRY"
GT_RULES = ("vprbench_npy", "file", "tolerance")
SORTS = ("digits", "name")
SOURCE_KINDS = ("archive", "page")
DEFAULT_DATA_DIR = "data/raw"  # where datasets' folders are looked for and fetched to (also $VPR_DATA_DIR)
DATA_DIR_ENV = "VPR_DATA_DIR"
_KEYS = {"title", "folders", "queries", "refs", "glob", "sort", "gt", "params", "sources", "citation",
         "thesis", "extends"}
_DIGITS = re.compile(r"\d+")


@dataclass(frozen=True)
class Source:
    url: str
    kind: str = "archive"
    sha256: str | None = None
    note: str = ""
    unpacked_bytes: int | None = None  # what the archive unpacks to: `vpr fetch` writes no more


@dataclass(frozen=True)
class DatasetEntry:
    name: str
    title: str
    folders: tuple[str, ...]
    queries: str
    refs: str
    globs: tuple[str, ...]
    sort: str
    gt_rule: str
    gt_file: str | None
    gt_n: int | None
    params: dict[str, dict[str, Any]] = field(default_factory=dict)
    sources: tuple[Source, ...] = ()
    citation: str = ""
    thesis: bool = False
    origin: str = ""

    def candidates(self, data_dir: Path) -> list[Path]:
        """Folders where the dataset may be: each name under `data_dir`, then `data_dir` itself."""
        return [data_dir / f for f in self.folders] + [data_dir]

    def locate(self, data_dir: Path) -> Path:
        """The first candidate holding both image folders, else VprError saying where it looked."""
        for cand in self.candidates(data_dir):
            if (cand / self.queries).is_dir() and (cand / self.refs).is_dir():
                return cand
        looked = ", ".join(str(c) for c in self.candidates(data_dir))
        return_hint = self.fetch_hint(data_dir)
        raise VprError(f"dataset {self.name} ({self.title}) not found: looked for {self.queries}/ and {self.refs}/ "
                       f"in {looked}. {return_hint}")

    def fetch_hint(self, data_dir: Path) -> str:
        archives = [s for s in self.sources if s.kind == "archive"]
        if archives:
            return (f"Get it with `vpr fetch {self.name} --dest {data_dir}` (from {archives[0].url}), "
                    "or pass --data-dir DIR where it is.")
        pages = " or ".join(s.url for s in self.sources) or "its authors"
        return f"Download it from {pages} into {data_dir / self.folders[0]}, or pass --data-dir DIR where it is."

    def list_images(self, folder: Path) -> list[Path]:
        """Image files of one side, sorted by the entry's rule."""
        files = {p for g in self.globs for p in folder.glob(g) if p.is_file()}
        if self.sort == "name":
            return sorted(files, key=lambda p: p.name)
        return sorted(files, key=digits_key)


def digits_key(path: Path) -> tuple[int, str]:
    """Integer value of the digits in the file name (`images-00010.png` -> 10; none -> -1), then the name."""
    digits = "".join(_DIGITS.findall(path.stem))
    return (int(digits) if digits else -1, path.name)


def _fail(origin: str, key: str, message: str) -> VprError:
    key = key if key.isprintable() else repr(key)  # TOML keys may hold newlines; the message stays one line
    return VprError(f"{origin}: {key}: {message}")


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        raw = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise VprError(f"{path}: registry file not found") from None
    except OSError as exc:
        raise VprError(f"{path}: cannot read the registry file ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:  # RecursionError: nested too deep
        raise VprError(f"{path}: not valid TOML ({exc})") from None
    unknown = set(raw) - {"datasets"}
    if unknown:
        raise VprError(f"{path}: unknown top-level key(s) {sorted(unknown)}; entries go under [datasets.NAME]")
    datasets = raw.get("datasets", {})
    if not isinstance(datasets, dict):
        raise VprError(f"{path}: datasets: must be a table of [datasets.NAME] entries")
    return datasets


def _strings(origin: str, key: str, value: Any) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items or not all(isinstance(v, str) and v for v in items):
        raise _fail(origin, key, f"must be a non-empty string or list of strings, got {value!r}")
    return tuple(items)


def _list(origin: str, key: str, value: Any) -> list[Any]:
    if not isinstance(value, list):
        raise _fail(origin, key, f"must be a list of tables, got {value!r}")
    return value


def _escapes(value: str) -> bool:
    """True when `value` could name a path outside the folder it is joined to."""
    p = PurePosixPath(value.replace("\\", "/"))
    return p.is_absolute() or ".." in p.parts or (bool(p.parts) and ":" in p.parts[0]) or "\0" in value


def _relative(origin: str, key: str, value: Any) -> str:
    if not isinstance(value, str) or not value or _escapes(value):
        raise _fail(origin, key, f"must be a folder name inside the dataset folder, got {value!r}")
    return value


def _confined(origin: str, key: str, value: Any, inside: str) -> tuple[str, ...]:
    """Non-empty paths relative to `inside`: absolute paths and `..` are refused."""
    items = _strings(origin, key, value)
    for item in items:
        if _escapes(item) or not PurePosixPath(item.replace("\\", "/")).parts:
            raise _fail(origin, key, f"{item!r} is not a relative path inside {inside} "
                                     "(absolute paths and .. are refused)")
    return items


def parse_entry(name: str, raw: dict[str, Any], origin: str) -> DatasetEntry:
    """One validated entry from its TOML table (after `extends` was resolved)."""
    where = f"datasets.{name}"
    if slugify(name, "dataset") != name:
        raise _fail(origin, where, f"dataset names must be lowercase ids (a-z, 0-9, _, -); try {slugify(name)!r}")
    unknown = set(raw) - _KEYS
    if unknown:
        raise _fail(origin, where, f"unknown key(s) {sorted(unknown)} (known: {', '.join(sorted(_KEYS))})")
    for key in ("title", "queries", "refs", "gt"):
        if key not in raw:
            raise _fail(origin, f"{where}.{key}", "is required")
    if not isinstance(raw["title"], str):
        raise _fail(origin, f"{where}.title", "must be a string")
    sort = raw.get("sort", "digits")
    if sort not in SORTS:
        raise _fail(origin, f"{where}.sort", f"must be one of {', '.join(SORTS)}, got {sort!r}")
    gt = raw["gt"]
    if not isinstance(gt, dict) or gt.get("rule") not in GT_RULES:
        raise _fail(origin, f"{where}.gt.rule", f"must be one of {', '.join(GT_RULES)}, got {gt!r}")
    extra = set(gt) - {"rule", "file", "n"}
    if extra:
        raise _fail(origin, f"{where}.gt", f"unknown key(s) {sorted(extra)}")
    gt_n = gt.get("n")
    if gt["rule"] == "tolerance" and (not isinstance(gt_n, int) or isinstance(gt_n, bool) or gt_n < 0):
        raise _fail(origin, f"{where}.gt.n", f"must be an integer >= 0 for rule tolerance, got {gt_n!r}")
    gt_file = gt.get("file")
    if gt["rule"] != "tolerance":
        gt_file = _relative(origin, f"{where}.gt.file", gt_file)
    params = raw.get("params", {})
    if not isinstance(params, dict) or not all(isinstance(v, dict) for v in params.values()):
        raise _fail(origin, f"{where}.params", "must be tables of parameters per technique, e.g. [datasets.X.params.sad]")
    return DatasetEntry(
        name=name, title=raw["title"],
        folders=_confined(origin, f"{where}.folders", raw.get("folders", name), "--dest / --data-dir"),
        queries=_relative(origin, f"{where}.queries", raw["queries"]),
        refs=_relative(origin, f"{where}.refs", raw["refs"]),
        globs=_confined(origin, f"{where}.glob", raw.get("glob", ["*.jpg", "*.jpeg", "*.png"]), "the image folder"),
        sort=sort, gt_rule=gt["rule"], gt_file=gt_file, gt_n=gt_n if gt["rule"] == "tolerance" else None,
        params={k: dict(v) for k, v in params.items()},
        sources=tuple(_source(origin, f"{where}.sources[{i}]", s) for i, s in enumerate(_list(origin, f"{where}.sources", raw.get("sources", [])))),
        citation=str(raw.get("citation", "")), thesis=bool(raw.get("thesis", False)), origin=origin,
    )


def _source(origin: str, key: str, raw: Any) -> Source:
    if not isinstance(raw, dict) or not isinstance(raw.get("url"), str) or not raw["url"]:
        raise _fail(origin, key, "must be a table with a url")
    extra = set(raw) - {"url", "kind", "sha256", "note", "unpacked_bytes"}
    if extra:
        raise _fail(origin, key, f"unknown key(s) {sorted(extra)}")
    size = raw.get("unpacked_bytes")
    if size is not None and (not isinstance(size, int) or isinstance(size, bool) or size < 1):
        raise _fail(origin, f"{key}.unpacked_bytes", f"must be a whole number of bytes >= 1, got {size!r}")
    kind = raw.get("kind", "archive")
    if kind not in SOURCE_KINDS:
        raise _fail(origin, f"{key}.kind", f"must be one of {', '.join(SOURCE_KINDS)}, got {kind!r}")
    sha = raw.get("sha256") or None
    if sha is not None and not re.fullmatch(r"[0-9a-fA-F]{64}", str(sha)):
        raise _fail(origin, f"{key}.sha256", f"must be 64 hex digits, got {sha!r}")
    return Source(url=raw["url"], kind=kind, sha256=sha.lower() if sha else None, note=str(raw.get("note", "")),
                  unpacked_bytes=size)


def user_files(extra: list[Path] | tuple[Path, ...] = ()) -> list[Path]:
    env = [Path(p) for p in os.environ.get(ENV_VAR, "").split(os.pathsep) if p.strip()]
    return env + [Path(p) for p in extra]


def load_registry(extra: list[Path] | tuple[Path, ...] = ()) -> dict[str, DatasetEntry]:
    """Every entry, package first, then VPR_REGISTRY files, then `extra` files (later ones win).

    `extends = "NAME"` starts from entry NAME; an entry extending its own name starts from
    the definition it replaces (a user's file adjusting a package entry).
    """
    layers: dict[str, list[tuple[dict[str, Any], str]]] = {}
    for path in [PACKAGE_REGISTRY, *user_files(extra)]:
        for name, table in _read_toml(path).items():
            if not isinstance(table, dict):
                raise _fail(str(path), f"datasets.{name}", "must be a table")
            layers.setdefault(name, []).append((table, str(path)))
    return {name: parse_entry(name, _resolve(name, len(defs) - 1, layers, ()), defs[-1][1])
            for name, defs in layers.items()}


def _resolve(name: str, level: int, layers: dict[str, list[tuple[dict[str, Any], str]]],
             seen: tuple[tuple[str, int], ...]) -> dict[str, Any]:
    table, origin = layers[name][level]
    base = table.get("extends")
    if base is not None and not isinstance(base, str):
        raise _fail(origin, f"datasets.{name}.extends", f"must be a dataset name, got {base!r}")
    if base is None:
        return table
    if base == name:
        if level == 0:
            raise _fail(origin, f"datasets.{name}.extends", f"no earlier definition of {base!r} to extend")
        base_level = level - 1
    elif base in layers:
        base_level = len(layers[base]) - 1
    else:
        raise _fail(origin, f"datasets.{name}.extends", f"no dataset {base!r} to extend")
    if (base, base_level) in seen:
        raise _fail(origin, f"datasets.{name}.extends", f"cycle through {base!r}")
    merged = {k: v for k, v in _resolve(base, base_level, layers, (*seen, (name, level))).items() if k != "extends"}
    merged.update({k: v for k, v in table.items() if k != "extends"})
    return merged


def get_entry(name: str, extra: list[Path] | tuple[Path, ...] = ()) -> DatasetEntry:
    registry = load_registry(extra)
    entry = registry.get(name) or registry.get(slugify(name, "dataset"))
    if entry is None:
        raise VprError(f"unknown dataset {name!r}: the registry knows {', '.join(sorted(registry))} "
                       f"(add your own with --registry FILE or {ENV_VAR})")
    return entry


def default_data_dir() -> Path:
    """$VPR_DATA_DIR, else DEFAULT_DATA_DIR: where `vpr ingest images`, `vpr fetch` and `vpr pipeline` look."""
    return Path(os.environ.get(DATA_DIR_ENV) or DEFAULT_DATA_DIR)
