"""The README says what each make command runs."""

import os
import re

from conftest import REPO


def test_the_readme_says_what_every_make_target_runs():
    with open(os.path.join(REPO, "Makefile"), encoding="utf-8") as stream:
        phony = re.search(r"^\.PHONY:(.*)$", stream.read(), re.M).group(1).split()
    with open(os.path.join(REPO, "README.md"), encoding="utf-8") as stream:
        described = set(re.findall(r"^make ([\w-]+) +# \S", stream.read(), re.M))
    assert phony and set(phony) <= described, sorted(set(phony) - described)
