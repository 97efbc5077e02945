#!/usr/bin/env python3
"""Print the import circles between the modules of src/; exit 1 if there is any.

Usage: python3 tools/check-import-cycles.py [SRC_DIR]   (default: src/ of this checkout)

Each module file (`foo.rs`, `foo/mod.rs`) is read with its comments and string literals
removed; every path that starts with `crate::` (also `$crate::`), `super::`, `self::`, or
with the name of a child module of the file, is resolved to the module file it names
(`use` trees with braces included; `super::` inside an inline `mod tests { .. }` counts
from the inline module). A name that a `mod.rs` only re-exports (`pub use child::Name`)
resolves to the child that defines it.

The check runs on every directory level: at `src/` the nodes are the top-level modules
(`control`, `sim`, `error.rs`, ...; everything under `src/control/` is one node), at
`src/control/` its files and subdirectories, and so on. An edge A -> B exists when a file
inside A names a path into B. `lib.rs`, `main.rs` and each directory's own `mod.rs` are
the directory's facade (they declare and re-export the children), not nodes of that level,
so a child that uses an item of its parent's `mod.rs` is no circle, but two siblings (or two
layers) that reach each other, directly or through others, are.
"""

import os
import re
import sys
from collections import defaultdict

IDENT = r"[A-Za-z_][A-Za-z0-9_]*"


def strip_comments_and_strings(text):
    """The source with comments, string and char literals blanked (newlines kept)."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            i = j
        elif text.startswith("/*", i):
            depth, j = 1, i + 2
            while j < n and depth:
                if text.startswith("/*", j):
                    depth, j = depth + 1, j + 2
                elif text.startswith("*/", j):
                    depth, j = depth - 1, j + 2
                else:
                    j += 1
            out.append("\n" * text.count("\n", i, j))
            i = j
        elif c == "r" and re.match(r'r#*"', text[i:i + 10]) and (i == 0 or not re.match(r"[A-Za-z0-9_]", text[i - 1])):
            m = re.match(r'r(#*)"', text[i:])
            end = '"' + m.group(1)
            j = text.find(end, i + len(m.group(0)))
            j = n if j < 0 else j + len(end)
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append('""' + "\n" * text.count("\n", i, j))
            i = j + 1
        elif c == "'":
            m = re.match(r"'(\\.[^']*|[^\\'])'", text[i:])
            if m:  # a char literal (a lifetime has no closing quote)
                out.append("' '")
                i += len(m.group(0))
            else:
                out.append(c)
                i += 1
        else:
            out.append(c)
            i += 1
    return "".join(out)


def expand_use_tree(tree):
    """`a::{b, c::{d, e}, self}` -> [[a, b], [a, c, d], [a, c, e], [a]] (`as` already removed)."""
    tree = re.sub(r"\s+", "", tree)
    paths = []

    def walk(prefix, s):
        # split s at top-level commas
        parts, depth, cur = [], 0, ""
        for ch in s:
            if ch == "{":
                depth += 1
            elif ch == "}":
                depth -= 1
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
            else:
                cur += ch
        if cur:
            parts.append(cur)
        for p in parts:
            if "{" in p:
                head, rest = p.split("{", 1)
                head_segs = [x for x in head.split("::") if x]
                walk(prefix + head_segs, rest[: rest.rfind("}")])
            else:
                segs = [x for x in p.split("::") if x]
                if segs and segs[-1] == "self":
                    segs = segs[:-1]
                paths.append(prefix + segs)

    walk([], tree)
    return paths


def use_paths(code):
    """Yield (offset, [segments], is_pub_use) for every `use` item and inline path."""
    for m in re.finditer(r"\b(pub(\([^)]*\))?\s+)?use\s+([^;]+);", code):
        tree = re.sub(r"\s+as\s+" + IDENT, "", m.group(3))
        for segs in expand_use_tree(tree):
            yield m.start(), segs, bool(m.group(1))
    blanked = re.sub(r"\buse\s+[^;]+;", lambda mm: " " * len(mm.group(0)), code)
    for m in re.finditer(r"(?<![A-Za-z0-9_:])\$?((?:crate|super|self)(?:\s*::\s*" + IDENT + r")+)", blanked):
        segs = [s.strip() for s in m.group(1).split("::")]
        yield m.start(), segs, False


class Tree:
    def __init__(self, src):
        self.src = os.path.abspath(src)
        self.files = {}  # module path tuple -> file path
        for root, _dirs, names in os.walk(self.src):
            for name in names:
                if not name.endswith(".rs"):
                    continue
                rel = os.path.relpath(os.path.join(root, name), self.src)
                parts = rel[:-3].split(os.sep)
                if parts[-1] == "mod":
                    parts = parts[:-1]
                if parts in (["lib"], ["main"]):
                    parts = []
                    if name == "main.rs":
                        continue  # the binary: it names the library as `stickslip::`
                self.files[tuple(parts)] = os.path.join(root, name)
        self.code = {m: strip_comments_and_strings(open(f, encoding="utf-8").read()) for m, f in self.files.items()}
        self.reexports = {m: self._reexports(m) for m in self.files}

    def _reexports(self, mod):
        """name -> module it is re-exported from (`pub use child::Name` in `mod`)."""
        names = {}
        code = self.code[mod]
        for m in re.finditer(r"\bpub(\([^)]*\))?\s+use\s+([^;]+);", code):
            raw = m.group(2)
            for segs in expand_use_tree(re.sub(r"\s+as\s+(" + IDENT + ")", r"@\1", raw)):
                last = segs[-1] if segs else ""
                alias = last.split("@")[1] if "@" in last else last
                segs = segs[:-1] + [last.split("@")[0]] if segs else segs
                target = self.resolve(mod, segs, follow=False)
                if target is not None and target != mod:
                    names[alias] = target
        return names

    def resolve(self, here, segs, follow=True, inline_depth=0):
        """The deepest module file that the path `segs`, written in module `here`, names."""
        if not segs:
            return None
        base = list(here)
        i = 0
        if segs[0] == "crate":
            base, i = [], 1
        elif segs[0] == "self":
            i = 1
        elif segs[0] == "super":
            ups = 0
            while i < len(segs) and segs[i] == "super":
                ups, i = ups + 1, i + 1
            ups -= inline_depth  # `super` out of an inline module stays in the file
            if ups > 0:
                base = base[: len(base) - ups]
        elif tuple(base + [segs[0]]) not in self.files:
            return None  # an external crate, a std path or a local name
        mod = tuple(base)
        while i < len(segs) and tuple(list(mod) + [segs[i]]) in self.files:
            mod = tuple(list(mod) + [segs[i]])
            i += 1
        if follow and i < len(segs) and mod in self.reexports and segs[i] in self.reexports.get(mod, {}):
            mod = self.reexports[mod][segs[i]]
        return mod if mod in self.files else None

    def inline_depths(self, code):
        """For each offset: how many inline `mod name {` blocks enclose it."""
        depth_at = [0] * (len(code) + 1)
        stack, braces = [], 0
        pending = set(m.end() - 1 for m in re.finditer(r"\bmod\s+" + IDENT + r"\s*\{", code))
        inline = 0
        for k, ch in enumerate(code):
            if ch == "{":
                braces += 1
                if k in pending:
                    stack.append(braces)
                    inline += 1
            elif ch == "}":
                if stack and stack[-1] == braces:
                    stack.pop()
                    inline -= 1
                braces -= 1
            depth_at[k] = inline
        return depth_at

    def edges(self):
        """(from module, to module) for every path that one module file names in another."""
        out = set()
        for mod, code in self.code.items():
            depths = self.inline_depths(code)
            for off, segs, _is_pub in use_paths(code):
                target = self.resolve(mod, segs, inline_depth=depths[off])
                if target is not None and target != mod:
                    out.add((mod, target))
        return out


def cycles(nodes, edges):
    """Strongly connected components with more than one node (Tarjan), and one cycle in each."""
    adj = defaultdict(set)
    for a, b in edges:
        adj[a].add(b)
    index, low, on, stack, comps, counter = {}, {}, set(), [], [], [0]

    def strong(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(adj[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(nodes):
        if v not in index:
            strong(v)
    result = []
    for comp in comps:
        members = set(comp)
        start = comp[0]
        # shortest cycle through `start` inside the component (BFS back to start)
        prev, frontier, found = {start: None}, [start], None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(adj[v]):
                    if w == start:
                        found = v
                        break
                    if w in members and w not in prev:
                        prev[w] = v
                        nxt.append(w)
                if found is not None:
                    break
            frontier = nxt
        path, v = [], found
        while v is not None:
            path.append(v)
            v = prev[v]
        result.append((comp, list(reversed(path)) + [start]))
    return result


def name(mod, level):
    parts = list(mod)
    return "/".join(parts) if parts else "lib.rs"


def main():
    src = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "src")
    tree = Tree(src)
    edges = tree.edges()
    dirs = sorted({m[:k] for m in tree.files for k in range(len(m))} | {()}, key=lambda d: (len(d), d))
    dirs = [d for d in dirs if any(len(m) > len(d) and m[: len(d)] == d for m in tree.files)]
    found = 0
    for d in dirs:
        depth = len(d)
        children = {m[depth] for m in tree.files if len(m) > depth and m[:depth] == d}
        level_edges = set()
        for a, b in edges:
            if len(a) > depth and len(b) > depth and a[:depth] == d and b[:depth] == d and a[depth] != b[depth]:
                level_edges.add((a[depth], b[depth]))
        for comp, cyc in cycles(children, level_edges):
            found += 1
            where = "src/" + "/".join(d) + ("/" if d else "")
            print(f"circle in {where}: {' -> '.join(cyc)}   (all of: {', '.join(comp)})")
            for a, b in zip(cyc, cyc[1:]):
                files = sorted("/".join(x) for x, y in edges
                               if len(x) > depth and len(y) > depth and x[:depth] == d and y[:depth] == d
                               and x[depth] == a and y[depth] == b)
                targets = sorted({"/".join(y) for x, y in edges
                                  if len(x) > depth and len(y) > depth and x[:depth] == d and y[:depth] == d
                                  and x[depth] == a and y[depth] == b})
                print(f"    {a} -> {b}: {', '.join(sorted(set(files)))} name {', '.join(targets)}")
    n_mod = len(tree.files)
    if found:
        print(f"{found} import circle(s) among {n_mod} module files of {os.path.relpath(tree.src)}")
        return 1
    print(f"no import circle among {n_mod} module files of {os.path.relpath(tree.src)} ({len(edges)} imports between them, {len(dirs)} directory levels checked)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
