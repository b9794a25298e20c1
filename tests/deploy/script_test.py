"""What the Python tests of tests/deploy share: ctest's skip code, skipping when a binary is
not built, and a list of failed checks that ends the test with every failure at once."""
import os
import sys

SKIP = 77  # ctest's SKIP_RETURN_CODE for these tests (tests/deploy/CMakeLists.txt)


def skip(reason):
    print(f"SKIPPED: {reason}")
    sys.exit(SKIP)


def require_built(*binaries):
    for binary in binaries:
        if not os.access(binary, os.X_OK):
            skip(f"{binary} is not built")


class Checks:
    def __init__(self):
        self.failures = []

    def check(self, condition, message):
        """Records `message` when `condition` is false; returns the condition."""
        if not condition:
            self.failures.append(message)
        return condition

    def finish(self, summary):
        """Exits 1 listing every failure, or prints `summary` and returns."""
        if self.failures:
            print("FAILED:\n" + "\n".join(self.failures))
            sys.exit(1)
        print(summary)
