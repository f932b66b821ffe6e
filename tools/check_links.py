#!/usr/bin/env python3
"""Check the relative links of the Markdown documentation.

Reads README.md, python/README.md and every docs/**/*.md (or the files given as arguments),
finds each inline link or image `[text](target)` outside code spans and fenced code blocks,
and checks that every relative target exists (a file or a directory) and, where the target has
a `#anchor`, that the anchor is a heading of that Markdown file (an anchor alone points into
the file itself). Anchors are GitHub's heading slugs: the heading's text without Markdown
emphasis or code marks, lower-cased, every character but letters, digits, spaces, hyphens and
underscores removed, spaces turned into hyphens; a repeated slug gets `-1`, `-2`, ... appended.
Links with a scheme (`https:`, `mailto:`) are not checked.

Prints one line per broken link (`file:line: target: why`) and exits 1 if there is any.

    python3 tools/check_links.py                    # README.md, python/README.md, docs/**/*.md
    python3 tools/check_links.py docs/cluster.md    # these files (paths from the repository root)
"""

import glob
import os
import re
import sys
import unicodedata

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^\s*(```|~~~)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
ANCHORS = {}  # path -> the anchors of its headings


def default_files():
    files = ["README.md", "python/README.md"]
    files += sorted(glob.glob("docs/**/*.md", recursive=True))
    return [f for f in files if os.path.exists(os.path.join(ROOT, f))]


def lines_outside_code(text):
    """(line number, line) for the lines outside fenced code blocks, code spans blanked."""
    fenced = False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield number, re.sub(r"`[^`]*`", lambda m: " " * len(m.group(0)), line)


def slug(heading):
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link's text only
    text = text.replace("`", "").replace("*", "")
    text = re.sub(r"(?<!\w)_|_(?!\w)", "", text)  # emphasis marks, not snake_case
    text = unicodedata.normalize("NFC", text).lower()
    text = "".join(c for c in text if c.isalnum() or c in " -_")
    return text.replace(" ", "-")


def anchors(path):
    if path not in ANCHORS:
        seen, found = {}, set()
        with open(path, encoding="utf-8") as f:
            text = f.read()
        fenced = False
        for line in text.splitlines():
            if FENCE.match(line):
                fenced = not fenced
                continue
            m = None if fenced else HEADING.match(line)
            if m:
                base = slug(m.group(2))
                n = seen.get(base, 0)
                seen[base] = n + 1
                found.add(base if n == 0 else f"{base}-{n}")
        ANCHORS[path] = found
    return ANCHORS[path]


def check(file):
    problems = []
    path = os.path.join(ROOT, file)
    with open(path, encoding="utf-8") as f:
        text = f.read()
    for number, line in lines_outside_code(text):
        for m in LINK.finditer(line):
            target = m.group(1)
            if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target):
                continue
            name, _, anchor = target.partition("#")
            dest = os.path.normpath(os.path.join(os.path.dirname(path), name)) if name else path
            if not os.path.exists(dest):
                problems.append(f"{file}:{number}: {target}: no such file")
                continue
            if anchor and dest.endswith(".md") and os.path.isfile(dest):
                if anchor not in anchors(dest):
                    problems.append(f"{file}:{number}: {target}: no heading with this anchor")
    return problems


def main(argv):
    os.chdir(ROOT)
    files = argv or default_files()
    problems = [p for f in files for p in check(f)]
    for p in problems:
        print(p)
    print(f"{len(files)} files, {len(problems)} broken links", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
