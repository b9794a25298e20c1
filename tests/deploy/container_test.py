#!/usr/bin/python3
"""Checks deploy/container/Containerfile without a container engine (none runs here):
- a multi-stage build on Debian 12: a build stage, and a final stage that copies the
  binaries from it and runs as a non-root USER;
- the build stage installs only packages that scripts/packages.txt lists, and all of that
  list's compilers, build tools and -dev packages (a -dev package added for a new
  find_package() must reach the image build too);
- the runtime stage installs what the built binaries load: every shared library `ldd` finds
  comes from a package that the runtime list, or its Depends as dpkg records them here,
  brings in (libc6 is in every Debian image), and nothing listed is left unused.

Usage: container_test.py CONTAINERFILE PACKAGES_TXT BINARY...
Exits 77 (SKIPPED) when a binary is not built.
"""
import os
import re
import subprocess
import sys

from script_test import Checks, require_built

IN_EVERY_DEBIAN_IMAGE = {"libc6"}
# Listed for what the binaries do at run time, not for what they link: TLS roots.
RUNTIME_EXTRAS = {"ca-certificates"}

containerfile, packages_txt, *binaries = sys.argv[1:]
require_built(*binaries)
checks = Checks()
check = checks.check


text = open(containerfile).read()
# Join continuation lines so that one instruction is one line.
instructions = [line.strip() for line in re.sub(r"\\\n", " ", text).splitlines()
                if line.strip() and not line.strip().startswith("#")]

stages = []
for instruction in instructions:
    keyword, _, rest = instruction.partition(" ")
    if keyword.upper() == "FROM":
        stages.append({"from": rest.split(), "instructions": []})
    else:
        check(stages, f"instruction before FROM: {instruction}")
        stages[-1]["instructions"].append((keyword.upper(), rest))

check(len(stages) >= 2, f"expected a multi-stage build, found {len(stages)} stage(s)")
build_stage, runtime_stage = stages[0], stages[-1]
check(build_stage["from"][0] == "debian:12" and build_stage["from"][1:] == ["AS", "build"],
      f"the first stage must be FROM debian:12 AS build, is FROM {' '.join(build_stage['from'])}")
check(re.fullmatch(r"debian:12(-slim)?", runtime_stage["from"][0]),
      f"the final stage must be Debian 12, is {runtime_stage['from'][0]}")


def installed_by(stage):
    packages = []
    for keyword, rest in stage["instructions"]:
        if keyword == "RUN":
            for command in re.findall(r"apt-get install ([^&]*)", rest):
                packages += [word for word in command.split() if not word.startswith("-")]
    return packages


runtime_users = [rest.split(":")[0] for keyword, rest in runtime_stage["instructions"] if keyword == "USER"]
check(runtime_users and runtime_users[-1] not in ("root", "0"),
      f"the final stage must end as a non-root USER, has {runtime_users}")
check(any(keyword == "COPY" and "--from=build" in rest for keyword, rest in runtime_stage["instructions"]),
      "the final stage copies nothing from the build stage")

listed = set()
for line in open(packages_txt):
    name = line.split("#")[0].strip()
    if name:
        listed.add(name)
build_packages = set(installed_by(build_stage))
for package in sorted(build_packages - listed):
    check(False, f"build stage installs {package}, which scripts/packages.txt lacks")
BUILD_TOOLS = {"build-essential", "cmake", "ninja-build", "pkg-config"}
for package in sorted(listed - build_packages):
    check(not (package.endswith("-dev") or package.startswith("protobuf-compiler")
               or package in BUILD_TOOLS),
          f"scripts/packages.txt lists {package} to build with, which the build stage lacks")


def installed_packages():
    """{package: its Depends and Pre-Depends clauses} for every package installed here, from
    one dpkg-query call."""
    listing = subprocess.run(
        ["dpkg-query", "-W", "-f=${Package}\t${db:Status-Status}\t${Depends}, ${Pre-Depends}\n"],
        capture_output=True, text=True, check=True).stdout
    packages = {}
    for line in listing.splitlines():
        name, status, depends = line.split("\t")
        if status == "installed":
            packages[name] = [c.strip() for c in depends.split(",") if c.strip()]
    return packages


def closure(roots, installed):
    """Packages that installing `roots` brings in, following Depends and Pre-Depends of the
    versions installed here (an alternative counts when it is installed)."""
    seen, todo = set(), list(roots)
    while todo:
        package = todo.pop()
        if package in seen:
            continue
        seen.add(package)
        for clause in installed.get(package, []):
            for alternative in clause.split("|"):
                name = alternative.split()[0].split(":")[0]
                if name in installed:
                    todo.append(name)
                    break
    return seen


def library_packages(binaries):
    """{package: a library path} for every shared library that `ldd` finds in `binaries`."""
    libraries = set()
    for binary in binaries:
        ldd = subprocess.run(["ldd", binary], capture_output=True, text=True, check=True).stdout
        libraries.update(re.findall(r"=> (/\S+)", ldd))
    # dpkg records a file under one of its names: with /usr merged, /lib/x.so may be known as
    # /lib/x.so or /usr/lib/x.so, and a symlink under its own name or its target's.
    names_of = {}
    for library in libraries:
        for path in (library, os.path.realpath(library)):
            for name in (path, re.sub(r"^/usr/", "/", path), "/usr" + path):
                names_of.setdefault(name, set()).add(library)
    owners = subprocess.run(["dpkg", "-S", *sorted(names_of)], capture_output=True, text=True)
    packages, owned = {}, set()
    for line in owners.stdout.splitlines():
        names, _, path = line.partition(": ")
        for library in names_of.get(path, ()):
            owned.add(library)
            for name in names.split(", "):
                packages[name.split(":")[0]] = library
    for library in sorted(libraries - owned):
        check(False, f"{library} belongs to no Debian package")
    return packages


installed = installed_packages()
runtime = set(installed_by(runtime_stage))
for package in runtime - RUNTIME_EXTRAS:
    check(package in installed,
          f"runtime stage installs {package}, which is not what the binaries here were linked with")
provided = closure(runtime - RUNTIME_EXTRAS, installed) | IN_EVERY_DEBIAN_IMAGE
needed = library_packages(binaries)
for package, path in sorted(needed.items()):
    check(package in provided, f"the runtime stage lacks {package} (for {path})")
for package in sorted(runtime - RUNTIME_EXTRAS):
    check(package in needed, f"the runtime stage installs {package}, which no binary loads")

checks.finish(f"Containerfile: {len(stages)} stages; the runtime list covers the {len(needed)} "
              f"packages whose libraries {len(binaries)} binaries load")
