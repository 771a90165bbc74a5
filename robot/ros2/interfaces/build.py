"""Generates and compiles the Python type support of the interface packages beside this file.

PyPI has no wheels for ``nav2_msgs``, ``control_msgs``, ``tf2_msgs`` or ``py_trees_ros_interfaces``,
but the ``ros-jazzy-*`` wheels carry the rosidl generators, their templates and the headers and
libraries of every package these interfaces build on. Run with the venv's interpreter (``make venv``
does, through ``.ci/generate-ros-interfaces``), this module installs each package into that venv as
its prefix, the layout a ROS 2 install has:

- ``share/<pkg>/{msg,srv,action}``: the interface files, their ``.idl`` and ``.json`` type
  descriptions (with the RIHS01 type hashes);
- ``include/<pkg>/<pkg>/...``: the C headers; ``lib/lib<pkg>__rosidl_*.so``: the C type support
  (``rosidl_generator_c``, ``rosidl_typesupport_c``, ``..._fastrtps_c``, ``..._introspection_c``) and
  the Python conversion library (``rosidl_generator_py``);
- ``lib/python3.12/site-packages/<pkg>``: the Python package (``import nav2_msgs.action``) with its
  three extension modules; ``share/ament_index/resource_index``: the package's index entries.

The steps are the ones ``rosidl_generate_interfaces`` performs in CMake: ``.msg``/``.srv``/
``.action`` to ``.idl`` (``rosidl_adapter``), the type hashes (``rosidl_generator_type_description``),
then the code generators, each called through its generator class (the ``rosidl generate`` command
refuses to run on these wheels: each ships its entry points twice). The packages generate in
parallel processes, the sources compile in parallel (gcc, g++ ``-std=c++17``), then link in the
order the libraries need each other. Link order matters: Debian's gcc links ``--as-needed`` and
the build's own library folder must come before the venv's, or a stale copy left in the venv is
linked.

What was built is recorded in ``<venv>/.ros-interfaces.json``, keyed on the versions of every
installed ``ros-*`` distribution and numpy, the Python version and the content of the interface files and of
this module: a run with the same key and every recorded file present does nothing.

The module is one pipeline (generate, compile, link, install, record) and stays whole: it runs as
a script with nothing but the venv's interpreter, before the project itself is importable.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import importlib
import io
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "INTERFACE_ROOT",
    "PACKAGES",
    "TYPESUPPORTS",
    "BuildError",
    "Generated",
    "build",
    "build_key",
    "is_up_to_date",
    "main",
]

INTERFACE_ROOT = Path(__file__).resolve().parent
"""The folder holding one sub-folder of interface files per package."""

PACKAGES = ("tf2_msgs", "nav2_msgs", "control_msgs", "py_trees_ros_interfaces")
"""The interface packages built, each a folder of ``INTERFACE_ROOT``."""

TYPESUPPORTS = ("rosidl_typesupport_c", "rosidl_typesupport_fastrtps_c", "rosidl_typesupport_introspection_c")
"""The C type supports the Python extension modules are built for (one module each)."""

STAMP_NAME = ".ros-interfaces.json"
PROG = "generate-ros-interfaces"
KINDS = ("msg", "srv", "action")
RUNTIME_LIBS = (
    "rosidl_runtime_c", "rosidl_typesupport_c", "rosidl_typesupport_fastrtps_c", "rosidl_typesupport_fastrtps_cpp",
    "rosidl_typesupport_introspection_c", "rosidl_dynamic_typesupport", "fastcdr", "rmw", "rcpputils", "rcutils",
)
"""Libraries of the runtime every generated library may link (``--as-needed`` keeps the used ones)."""
RUNTIME_INCLUDES = ("rosidl_", "rmw", "rcutils", "rcpputils", "fastcdr")
"""Prefixes of the header folders of that runtime under ``<venv>/include``."""

# generator name -> (module, class) of its rosidl generator extension; loaded by name, as rosidl_cli does
_GENERATOR_CLASSES = {
    "type_description": ("rosidl_generator_type_description.cli", "HashTypeDescription"),
    "c": ("rosidl_generator_c.cli", "GenerateC"),
    "typesupport_c": ("rosidl_typesupport_c.cli", "GenerateCTypesupport"),
    "fastrtps_c": ("rosidl_typesupport_fastrtps_c.cli", "GenerateFastRTPSCTypesupport"),
    "introspection_c": ("rosidl_typesupport_introspection_c.cli", "GenerateIntrospectionCTypesupport"),
    "py": ("rosidl_generator_py.cli", "GeneratePython"),
}
_ADAPTERS = {kind: (f"rosidl_adapter.{kind}", f"convert_{kind}_to_idl") for kind in KINDS}


class BuildError(RuntimeError):
    """A step of the build failed; the message is one line for the user, ``detail`` the tool's output."""

    def __init__(self, message: str, detail: str = "") -> None:
        super().__init__(message)
        self.detail = detail

    def __reduce__(self) -> tuple[type[BuildError], tuple[str, str]]:
        return BuildError, (str(self), self.detail)  # raised in a worker process, re-raised here


@dataclass
class Generated:
    """The generated sources of one package.

    Attributes:
        package: The package name.
        dependencies: Every interface package its types refer to, directly or not.
        sources: Library name (``<pkg>__rosidl_generator_c`` ...) or extension module name
            (``<pkg>_s__rosidl_typesupport_c``) -> its C or C++ sources.
    """

    package: str
    dependencies: list[str]
    sources: dict[str, list[str]] = field(default_factory=dict)


def _load(module: str, name: str) -> Any:
    return getattr(importlib.import_module(module), name)


def _site_packages(prefix: Path) -> Path:
    return Path(sysconfig.get_paths(vars={"base": str(prefix), "platbase": str(prefix)})["purelib"])


def _interface_files(package: str) -> list[Path]:
    root = INTERFACE_ROOT / package
    return sorted(p.relative_to(root) for kind in KINDS for p in (root / kind).glob(f"*.{kind}"))


def _venv_interface_packages(prefix: Path) -> list[str]:
    share = prefix / "share"
    return sorted(d.name for d in share.iterdir()
                  if d.name not in PACKAGES and any((d / kind).glob("*.idl") for kind in KINDS))


def _referenced_packages(json_files: Iterable[Path]) -> set[str]:
    """The packages a set of type descriptions refers to (each description holds its type's closure)."""
    packages: set[str] = set()
    for path in json_files:
        description = json.loads(path.read_text())["type_description_msg"]
        for referenced in description["referenced_type_descriptions"]:
            packages.add(referenced["type_name"].split("/", 1)[0])
    return packages


def _dependencies(prefix: Path, package: str, descriptions: Iterable[Path], has_actions: bool) -> list[str]:
    """Every installed package whose headers and libraries the generated code of ``package`` needs.

    The type descriptions name the packages of the types' fields; an action's type support also
    uses ``action_msgs`` (goal status and cancel service), whose own dependencies follow from its
    descriptions.
    """
    found = _referenced_packages(descriptions) - {package}
    if has_actions:
        found |= {"action_msgs"} | _referenced_packages((prefix / "share" / "action_msgs").rglob("*.json"))
    missing = sorted(p for p in found if not (prefix / "share" / p).is_dir())
    if missing:
        raise BuildError(f"{package} needs interface package(s) {', '.join(missing)}, not installed in {prefix}")
    return sorted(found)


def _generate(package: str, prefix: str, work: str) -> Generated:
    """Generates every source of ``package`` under ``work`` (runs in a worker process)."""
    try:
        return _generate_sources(package, Path(prefix), Path(work))
    except BuildError:
        raise
    except Exception as e:  # a generator's own error: named for the user, its traceback kept as detail
        raise BuildError(f"generating {package} failed: {type(e).__name__}: {e}", traceback.format_exc()) from e


def _generate_sources(package: str, venv: Path, out: Path) -> Generated:
    os.environ["AMENT_PREFIX_PATH"] = str(venv)  # the generators find their templates through the ament index
    share = out / "share" / package
    include_paths = [str(venv / "share" / name) for name in _venv_interface_packages(venv)]
    idl_files: list[str] = []
    with contextlib.redirect_stdout(io.StringIO()):  # the adapters print every file they read and write
        for rel in _interface_files(package):
            (share / rel.parent).mkdir(parents=True, exist_ok=True)
            shutil.copyfile(INTERFACE_ROOT / package / rel, share / rel)
            convert = _load(*_ADAPTERS[rel.parent.name])
            idl = convert(share, package, rel, share / rel.parent)
            idl_files.append(f"{share}:{Path(idl).relative_to(share).as_posix()}")
        hasher = _load(*_GENERATOR_CLASSES["type_description"])("type_description")
        descriptions = hasher.generate_type_hashes(package, idl_files, include_paths, share)
        gen = out / "gen"
        for name in ("c", "typesupport_c", "fastrtps_c", "introspection_c", "py"):
            cls = _load(*_GENERATOR_CLASSES[name])
            if name == "typesupport_c":
                generator = cls(name, typesupport_implementations=list(TYPESUPPORTS[1:]))
            elif name == "py":
                generator = cls(name, typesupport_implementations=list(TYPESUPPORTS))
            else:
                generator = cls(name)
            extra = {"type_description_files": descriptions} if name == "c" else {}
            generator.generate(package, idl_files, include_paths, gen / name / package, **extra)
    (gen / "py" / package / "__init__.py").write_text("")
    index = out / "index" / package  # the package's ament index entries
    index.mkdir(parents=True)
    (index / "packages").write_text("")
    (index / "rosidl_interfaces").write_text("\n".join(sorted(
        str(p.relative_to(share)) for p in share.rglob("*") if p.suffix in (".idl", *(f".{k}" for k in KINDS)))))
    has_actions = any(rel.parent.name == "action" for rel in _interface_files(package))
    dependencies = _dependencies(venv, package, (Path(d) for d in descriptions), has_actions)

    def sources(folder: Path, pattern: str) -> list[str]:
        return sorted(str(p) for p in folder.rglob(pattern))

    py = gen / "py" / package
    result = Generated(package, dependencies)
    result.sources[f"{package}__rosidl_generator_c"] = sources(gen / "c" / package, "*.c")
    result.sources[f"{package}__rosidl_typesupport_fastrtps_c"] = sources(gen / "fastrtps_c" / package, "*.cpp")
    result.sources[f"{package}__rosidl_typesupport_introspection_c"] = sources(gen / "introspection_c" / package,
                                                                               "*.c")
    result.sources[f"{package}__rosidl_typesupport_c"] = sources(gen / "typesupport_c" / package, "*.cpp")
    result.sources[f"{package}__rosidl_generator_py"] = [s for kind in KINDS for s in sources(py / kind, "*_s.c")]
    for ts in TYPESUPPORTS:
        result.sources[f"{package}_s__{ts}"] = [str(py / f"_{package}_s.ep.{ts}.c")]
    return result


def _run(cmd: Sequence[str], what: str) -> None:
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"{what} failed", f"$ {' '.join(cmd)}\n{proc.stdout}{proc.stderr}")


@dataclass
class _Toolchain:
    prefix: Path
    work: Path
    cc: str
    cxx: str
    includes: list[str]

    def compile(self, source: str) -> str:
        obj = str(self.work / "obj" / Path(source).relative_to(self.work / "gen")) + ".o"
        Path(obj).parent.mkdir(parents=True, exist_ok=True)
        if source.endswith(".cpp"):
            cmd = [self.cxx, "-std=c++17"]
        else:
            cmd = [self.cc, "-std=gnu11"]
        _run([*cmd, "-O2", "-fPIC", "-w", *self.includes, "-c", source, "-o", obj], f"compiling {source}")
        return obj

    def link(self, target: Path, objects: Sequence[str], libs: Sequence[str], rpath: str) -> None:
        target.parent.mkdir(parents=True, exist_ok=True)
        # the build's own libraries first: a stale copy in the venv must never be the one linked
        search = [f"-L{self.work / 'lib'}", f"-L{self.prefix / 'lib'}"]
        _run([self.cxx, "-shared", "-o", str(target), *objects, *search, *(f"-l{lib}" for lib in libs),
              f"-Wl,-rpath,{rpath}"], f"linking {target.name}")


def _toolchain(prefix: Path, work: Path, dependencies: Iterable[str]) -> _Toolchain:
    names = os.environ.get("CC", "gcc"), os.environ.get("CXX", "g++")
    cc, cxx = (shutil.which(name) for name in names)
    for name, path in zip(names, (cc, cxx), strict=True):
        if path is None:
            raise BuildError(f"{name} not found (apt-get install gcc g++)")
    assert cc is not None and cxx is not None
    python_include = sysconfig.get_paths()["include"]
    if not (Path(python_include) / "Python.h").is_file():
        raise BuildError(f"Python.h not found in {python_include} (install the Python development headers)")
    numpy_include = _load("numpy", "get_include")()
    gen = work / "gen"
    includes = [f"-I{gen / name}" for name in ("c", "typesupport_c", "fastrtps_c", "introspection_c", "py")]
    include_root = prefix / "include"
    runtime = (d.name for d in include_root.iterdir() if d.name.startswith(RUNTIME_INCLUDES))
    folders = sorted({*dependencies, *runtime})
    includes += [f"-I{include_root / name}" for name in folders if (include_root / name).is_dir()]
    includes += [f"-I{include_root}", f"-I{python_include}", f"-I{numpy_include}"]
    return _Toolchain(prefix, work, cc, cxx, includes)


def _link_plan(g: Generated) -> list[list[tuple[str, list[str]]]]:
    """The libraries of one package in waves (each wave links only against earlier ones)."""
    p, deps = g.package, g.dependencies

    def of(suffix: str) -> list[str]:
        return [f"{d}__{suffix}" for d in deps]

    generator_c = f"{p}__rosidl_generator_c"
    waves: list[list[tuple[str, list[str]]]] = [
        [(generator_c, of("rosidl_generator_c"))],
        [(f"{p}__{ts}", [generator_c, *of(ts), *of("rosidl_generator_c")]) for ts in TYPESUPPORTS],
        [(f"{p}__rosidl_generator_py", [generator_c, f"{p}__rosidl_typesupport_c", *of("rosidl_generator_py"),
                                        *of("rosidl_typesupport_c"), *of("rosidl_generator_c")])],
        [(f"{p}_s__{ts}", [f"{p}__rosidl_generator_py", f"{p}__{ts}", f"{p}__rosidl_typesupport_c", generator_c])
         for ts in TYPESUPPORTS],
    ]
    return [[(name, [*libs, *RUNTIME_LIBS]) for name, libs in wave] for wave in waves]


def _compile_and_link(tools: _Toolchain, generated: Sequence[Generated], jobs: int) -> None:
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        sources = [s for g in generated for files in g.sources.values() for s in files]
        objects = dict(zip(sources, pool.map(tools.compile, sources), strict=True))
        plans = [_link_plan(g) for g in generated]
        for wave in range(max(len(plan) for plan in plans)):
            tasks: list[Callable[[], None]] = []
            for g, plan in zip(generated, plans, strict=True):
                for name, libs in plan[wave]:
                    objs = [objects[s] for s in g.sources[name]]
                    if "_s__" in name:  # a Python extension module, beside its package's modules
                        target, rpath = tools.work / "gen" / "py" / g.package / f"{name}.so", "$ORIGIN/../../.."
                    else:
                        target, rpath = tools.work / "lib" / f"lib{name}.so", "$ORIGIN"

                    def task(target: Path = target, objs: list[str] = objs, libs: list[str] = libs,
                             rpath: str = rpath) -> None:
                        tools.link(target, objs, libs, rpath)

                    tasks.append(task)
            for future in [pool.submit(t) for t in tasks]:
                future.result()


def _installed_files(prefix: Path, work: Path, package: str) -> dict[Path, Path]:
    """Destination in the venv -> built file, for one package."""
    site = _site_packages(prefix)
    files: dict[Path, Path] = {}
    for src in (work / "share" / package).rglob("*"):
        if src.is_file():
            files[prefix / "share" / package / src.relative_to(work / "share" / package)] = src
    for name in ("c", "typesupport_c", "fastrtps_c", "introspection_c"):
        root = work / "gen" / name
        for src in (root / package).rglob("*"):
            if src.suffix in (".h", ".hpp"):
                files[prefix / "include" / package / src.relative_to(root)] = src
    for src in (work / "gen" / "py" / package).rglob("*"):
        if src.suffix in (".py", ".so"):
            files[site / src.relative_to(work / "gen" / "py")] = src
    for src in (work / "lib").glob(f"lib{package}__*.so"):
        files[prefix / "lib" / src.name] = src
    for resource in ("packages", "rosidl_interfaces"):
        files[prefix / "share" / "ament_index" / "resource_index" / resource / package] = \
            work / "index" / package / resource
    return files


def _remove_previous(prefix: Path, recorded: Iterable[str]) -> None:
    site = _site_packages(prefix)
    for package in PACKAGES:
        for folder in (prefix / "share" / package, prefix / "include" / package, site / package):
            shutil.rmtree(folder, ignore_errors=True)
    for rel in recorded:
        (prefix / rel).unlink(missing_ok=True)


def _stamp_path(prefix: Path) -> Path:
    return prefix / STAMP_NAME


def build_key(prefix: Path) -> str:
    """The key a build is recorded under: ``ros-*`` and numpy versions, Python, interface files, this module."""
    site = _site_packages(prefix)  # the extension modules compile against numpy's headers too
    ros = sorted(p.name for pattern in ("ros_*.dist-info", "numpy-*.dist-info") for p in site.glob(pattern))
    digest = hashlib.sha256()
    digest.update(json.dumps({"python": sys.version, "ros": ros}).encode())
    for package in PACKAGES:
        for rel in _interface_files(package):
            digest.update(f"{package}/{rel}\0".encode())
            digest.update((INTERFACE_ROOT / package / rel).read_bytes())
    digest.update(Path(__file__).read_bytes())
    return digest.hexdigest()


def is_up_to_date(prefix: Path, key: str) -> bool:
    """Whether the venv holds a complete build recorded under ``key``."""
    try:
        stamp = json.loads(_stamp_path(prefix).read_text())
    except (OSError, ValueError):
        return False
    return bool(stamp.get("key") == key and stamp.get("complete")
                and all((prefix / rel).exists() for rel in stamp.get("files", [])))


def build(prefix: Path, jobs: int, keep: Path | None = None, log: Callable[[str], None] = print) -> list[Path]:
    """Generates, compiles and installs every package of ``PACKAGES`` into the venv at ``prefix``.

    Args:
        prefix: The venv (the running interpreter's: the generators are imported from it).
        jobs: Parallel compiler processes.
        keep: A folder to build in and keep (a temporary folder otherwise): empty, or the folder
            of a previous build, which is replaced.
        log: Where progress lines go.

    Returns:
        The installed files.

    Raises:
        BuildError: A compiler is missing or a step failed.
    """
    start = time.monotonic()
    with contextlib.ExitStack() as stack:
        if keep is None:
            work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="ros-interfaces-")))
        else:
            work = keep.resolve()
            if work.is_dir() and any(work.iterdir()):
                if not (work / "gen").is_dir():
                    raise BuildError(f"{work} is neither empty nor a previous build folder")
                shutil.rmtree(work)
            work.mkdir(parents=True, exist_ok=True)
        _toolchain(prefix, work, ())  # a missing compiler fails before anything is generated
        with ProcessPoolExecutor(max_workers=min(jobs, len(PACKAGES))) as pool:
            generated = list(pool.map(_generate, PACKAGES, [str(prefix)] * len(PACKAGES),
                                      [str(work)] * len(PACKAGES)))
        tools = _toolchain(prefix, work, {d for g in generated for d in g.dependencies})
        n_sources = sum(len(files) for g in generated for files in g.sources.values())
        log(f"{PROG}: generated {', '.join(PACKAGES)} ({time.monotonic() - start:.1f} s); "
            f"compiling {n_sources} sources with {jobs} jobs")
        _compile_and_link(tools, generated, jobs)
        files: dict[Path, Path] = {}
        for package in PACKAGES:
            files.update(_installed_files(prefix, work, package))
        stamp = _stamp_path(prefix)
        try:
            recorded = json.loads(stamp.read_text()).get("files", [])
        except (OSError, ValueError):
            recorded = []
        rel = sorted(str(dst.relative_to(prefix)) for dst in files)
        # recorded before copying: an interrupted install is removed by the next run
        stamp.write_text(json.dumps({"complete": False, "files": sorted({*recorded, *rel})}))
        _remove_previous(prefix, recorded)
        for dst, src in files.items():
            dst.parent.mkdir(parents=True, exist_ok=True)
            partial = dst.with_name(f"{dst.name}.partial")
            shutil.copy2(src, partial)
            os.replace(partial, dst)  # a library a running process has mapped is replaced, never overwritten
    stamp.write_text(json.dumps({"key": build_key(prefix), "complete": True, "packages": list(PACKAGES),
                                 "files": rel}, indent=1))
    log(f"{PROG}: installed {len(files)} files into {prefix} ({time.monotonic() - start:.1f} s)")
    return sorted(files)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: builds unless the venv is up to date; a failure is one line on stderr and exit 1."""
    parser = argparse.ArgumentParser(prog=PROG, description="Generates and compiles the ROS 2 interface packages "
                                     "beside this file into the running venv.")
    parser.add_argument("--force", action="store_true", help="build even when the venv is up to date")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel compiler processes")
    parser.add_argument("--keep", type=Path, help="build in this folder and keep it")
    args = parser.parse_args(argv)
    prefix = Path(sys.prefix)
    if not args.force and is_up_to_date(prefix, build_key(prefix)):
        print(f"{PROG}: up to date ({', '.join(PACKAGES)})")
        return 0
    try:
        build(prefix, max(1, args.jobs), args.keep)
    except BuildError as e:
        if e.detail:
            print(e.detail, file=sys.stderr)
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
