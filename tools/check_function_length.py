#!/usr/bin/env python3
"""Lists production functions (src/, sim/, vision/; C and C++) longer than a limit.

    tools/check_function_length.py [--max N] [ROOT]

A function is a top-level brace block (depth 0 in the file, or depth 1 inside a C++
namespace or extern "C" block) whose opening is preceded by a ')' (optionally followed
by const/noexcept/override or a constructor's initialiser list); its length is the
number of lines from the line of its opening brace to the line of its closing brace,
both included. Comments, strings and character literals are skipped so that braces in
them do not count; struct, enum, union, class and initialiser bodies are not
functions. Prints one line per offender "path:line: name: N lines (limit M)" and exits
1 if there is any, 0 otherwise.
"""
import argparse
import os
import re
import sys

DIRS = ("src", "sim", "vision")
EXTS = (".c", ".cpp", ".h", ".hpp")


def strip(text):
    """Blanks comments, strings and char literals (newlines kept, so lines still count)."""
    out, i, n = [], 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append(re.sub(r"[^\n]", " ", text[i:j]))
            i = j
        elif c in "\"'":
            j = i + 1
            while j < n and text[j] != c and text[j] != "\n":
                j += 2 if text[j] == "\\" else 1
            out.append(c + " " * (min(j, n) - i - 1) + (c if j < n else ""))
            i = j + 1
        elif c == "#" and (i == 0 or text[i - 1] == "\n"):
            # Preprocessor line (with continuations): braces in macros are not bodies.
            j = i
            while True:
                k = text.find("\n", j)
                if k < 0:
                    k = n
                    break
                if text[k - 1] != "\\":
                    break
                j = k + 1
            out.append(re.sub(r"[^\n]", " ", text[i:k]))
            i = k
        else:
            out.append(c)
            i += 1
    return "".join(out)


HEAD = re.compile(r"\)\s*(const\s*|noexcept\s*|override\s*|final\s*)*(:(?!:)[^;]*)?$")
NAME = re.compile(r"([A-Za-z_~][A-Za-z_0-9:~]*)\s*\([^()]*(\([^()]*\)[^()]*)*\)[^()]*$")
# (strings are blanked by strip(): extern "C" reads extern " ")
CONTAINER = re.compile(r"\b(namespace\b[^;{}]*|extern\s*\"\s*\"\s*)$")
# A brace initialiser inside a constructor's initialiser list: ") : a_(a), b_{"
INIT_BRACE = re.compile(r"\)\s*:(?!:)[^;{}]*[A-Za-z_0-9>]\s*$")


def functions(text):
    """Yields (name, first line, line count) of each function in text."""
    s = strip(text)
    depth, stack = 0, []   # stack: (kind, start offset, depth at open)
    containers = 0         # open namespace / extern "C" blocks
    last = 0               # offset after the last ';', '{' or '}' at this level
    for i, c in enumerate(s):
        if c == "{":
            head = s[last:i].strip()
            funcs = [k for k in stack if k[0] != "container"]
            if not funcs and INIT_BRACE.search(head):
                stack.append(("init", i))
                depth += 1
                continue
            if not funcs and CONTAINER.search(s[last:i].rstrip()):
                containers += 1
                stack.append(("container", i))
            elif not funcs and HEAD.search(head) and "=" not in head.split("(")[0]:
                init = re.search(r"\)\s*:(?!:)", head)   # a constructor's initialiser list
                m = NAME.search(head[: init.start() + 1] if init else head)
                stack.append(("function:" + (m.group(1) if m else "?"), i))
            else:
                stack.append(("block", i))
            depth += 1
            last = i + 1
        elif c == "}":
            if stack:
                kind, start = stack.pop()
                if kind.startswith("function:"):
                    a = s.count("\n", 0, start) + 1
                    b = s.count("\n", 0, i) + 1
                    yield kind[9:], a, b - a + 1
                elif kind == "container":
                    containers -= 1
                elif kind == "init":
                    depth -= 1
                    continue
            depth -= 1
            last = i + 1
        elif c == ";":
            last = i + 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max", type=int, default=80, help="longest allowed function, in lines (80)")
    ap.add_argument("root", nargs="?", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    a = ap.parse_args()
    root = os.path.normpath(a.root)
    bad = 0
    for d in DIRS:
        for dirpath, dirnames, files in os.walk(os.path.join(root, d)):
            dirnames.sort()
            for f in sorted(files):
                if not f.endswith(EXTS):
                    continue
                p = os.path.join(dirpath, f)
                with open(p, encoding="utf-8", errors="replace") as fh:
                    text = fh.read()
                for name, line, n in functions(text):
                    if n > a.max:
                        print("%s:%d: %s: %d lines (limit %d)" % (os.path.relpath(p, root), line, name, n, a.max))
                        bad += 1
    if bad:
        print("%d production functions longer than %d lines: split them into named steps" % (bad, a.max))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
