#!/usr/bin/python3
"""Checks deploy/container/Containerfile without a container engine (none runs here):
- a multi-stage build on Debian 12: a build stage, and a final stage that copies the
  binaries from it and runs as a non-root USER;
- the build stage installs only packages that scripts/packages.txt lists;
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

SKIP = 77
IN_EVERY_DEBIAN_IMAGE = {"libc6"}
# Listed for what the binaries do at run time, not for what they link: TLS roots.
RUNTIME_EXTRAS = {"ca-certificates"}

containerfile, packages_txt, *binaries = sys.argv[1:]
for binary in binaries:
    if not os.access(binary, os.X_OK):
        print(f"SKIPPED: {binary} is not built")
        sys.exit(SKIP)

failures = []


def check(condition, message):
    if not condition:
        failures.append(message)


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
for package in installed_by(build_stage):
    check(package in listed, f"build stage installs {package}, which scripts/packages.txt lacks")


def dpkg_field(package, field):
    result = subprocess.run(["dpkg-query", "-W", "-f=${" + field + "}", package],
                            capture_output=True, text=True)
    return result.stdout if result.returncode == 0 else None


def closure(roots):
    """Packages that installing `roots` brings in, following Depends and Pre-Depends of the
    versions installed here (an alternative counts when it is installed)."""
    seen, todo = set(), list(roots)
    while todo:
        package = todo.pop()
        if package in seen:
            continue
        seen.add(package)
        depends = ", ".join(filter(None, (dpkg_field(package, "Depends"),
                                          dpkg_field(package, "Pre-Depends"))))
        for clause in filter(None, (c.strip() for c in depends.split(","))):
            for alternative in clause.split("|"):
                name = alternative.split()[0].split(":")[0]
                if dpkg_field(name, "Status") == "install ok installed":
                    todo.append(name)
                    break
    return seen


def library_packages(binary):
    packages = {}
    ldd = subprocess.run(["ldd", binary], capture_output=True, text=True, check=True).stdout
    for path in re.findall(r"=> (/\S+)", ldd):
        owner = subprocess.run(["dpkg", "-S", os.path.realpath(path)], capture_output=True, text=True)
        if owner.returncode != 0:
            owner = subprocess.run(["dpkg", "-S", path], capture_output=True, text=True)
        check(owner.returncode == 0, f"{binary}: {path} belongs to no Debian package")
        if owner.returncode == 0:
            packages[owner.stdout.split(":")[0]] = path
    return packages


runtime = set(installed_by(runtime_stage))
for package in runtime - RUNTIME_EXTRAS:
    check(dpkg_field(package, "Status") == "install ok installed",
          f"runtime stage installs {package}, which is not what the binaries here were linked with")
provided = closure(runtime - RUNTIME_EXTRAS) | IN_EVERY_DEBIAN_IMAGE
needed = {}
for binary in binaries:
    needed.update(library_packages(binary))
for package, path in sorted(needed.items()):
    check(package in provided, f"the runtime stage lacks {package} (for {path})")
for package in sorted(runtime - RUNTIME_EXTRAS):
    check(package in needed, f"the runtime stage installs {package}, which no binary loads")

if failures:
    print("FAILED:\n" + "\n".join(failures))
    sys.exit(1)
print(f"Containerfile: {len(stages)} stages; the runtime list covers the {len(needed)} packages "
      f"whose libraries {len(binaries)} binaries load")
