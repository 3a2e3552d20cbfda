"""A small, real Hugging Face Hub look-alike for tests, bound to 127.0.0.1.

It speaks the wire protocol that the unmodified ``huggingface_hub`` 1.x client uses for
``LeRobotDataset.push_to_hub`` and ``LeRobotDataset(repo_id)`` with Xet disabled
(``HF_HUB_DISABLE_XET=1``): repo create/delete/info, branches, tags, refs, preupload, LFS batch
("basic" transfer) + verify, NDJSON commits, README YAML validation, tree listing, commit log and
resolve (download) at any branch, tag or commit.

Storage is real: every hub repo is a bare git repository; commits are made with git plumbing
(``read-tree``/``update-index``/``write-tree``/``commit-tree``/``update-ref``), branches and tags are git
refs. LFS files are stored as standard pointer files in git and their content in a per-repo,
content-addressed store. Uploaded LFS objects are checked against their announced sha256 and size;
commits that reference missing or mismatched objects, binary content sent as a regular file, or
malformed paths are rejected. Unknown routes get 404 ``no route`` so that client drift fails loudly.

Authorization: a request carrying a bearer token other than ``token`` gets 401 with
``X-Error-Message: Invalid credentials in Authorization header`` (what the Hub sends); writes need
the token; private repos are invisible (401 ``RepoNotFound``) without it. LFS upload URLs carry their
own HMAC signature (the client PUTs them without Authorization, like presigned URLs).
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import hmac
import json
import os
import re
import secrets
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, unquote, urlsplit

import yaml

LFS_THRESHOLD = 10 * 1024 * 1024
LFS_POINTER_HEADER = b"version https://git-lfs.github.com/spec/v1\n"
BINARY_SUFFIXES = (
    ".parquet", ".arrow", ".mp4", ".avi", ".mkv", ".png", ".jpg", ".jpeg", ".npy", ".npz",
    ".safetensors", ".bin", ".pt", ".pth", ".ckpt", ".onnx", ".zip", ".tar", ".gz", ".h5",
)  # fmt: skip
GITATTRIBUTES = "".join(f"*{s} filter=lfs diff=lfs merge=lfs -text\n" for s in BINARY_SUFFIXES)
TYPE_PREFIX = {"model": "", "dataset": "datasets/", "space": "spaces/"}
ZERO_OID = "0" * 40

_SEG = r"[^/]+"
_API_REPO = rf"/api/(?P<t>models|datasets|spaces)/(?P<ns>{_SEG})/(?P<name>{_SEG})"
_FILE_REPO = rf"/(?:(?P<t>datasets|spaces)/)?(?P<ns>{_SEG})/(?P<name>{_SEG})"
_LFS_OBJECT = rf"/_lfs/(?P<rt>model|dataset|space)/(?P<ns>{_SEG})/(?P<name>{_SEG})/(?P<oid>[0-9a-f]{{64}})"
_REF_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]*(?:/[A-Za-z0-9_][A-Za-z0-9._-]*)*")
_REPO_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,95}")


class HubError(Exception):
    """An HTTP error answer: status, message (body ``error`` and ``X-Error-Message``), ``X-Error-Code``."""

    def __init__(self, status: int, message: str, code: str | None = None, extra: dict | None = None):
        super().__init__(message)
        self.status, self.message, self.code, self.extra = status, message, code, extra or {}


def _iso(ts: float | None = None) -> str:
    """The Hub's timestamp format (``%Y-%m-%dT%H:%M:%S.%fZ``, which huggingface_hub parses strictly)."""
    when = datetime.now(UTC) if ts is None else datetime.fromtimestamp(ts, UTC)
    return when.strftime("%Y-%m-%dT%H:%M:%S.") + f"{when.microsecond // 1000:03d}Z"


def lfs_pointer(oid: str, size: int) -> bytes:
    return LFS_POINTER_HEADER + f"oid sha256:{oid}\nsize {size}\n".encode()


def parse_lfs_pointer(data: bytes) -> tuple[str, int] | None:
    if len(data) > 512 or not data.startswith(LFS_POINTER_HEADER):
        return None
    m = re.search(rb"^oid sha256:([0-9a-f]{64})\nsize (\d+)\n?$", data[len(LFS_POINTER_HEADER) :], re.M)
    return (m[1].decode(), int(m[2])) if m else None


def _check_path(path: str) -> str:
    parts = path.split("/")
    if not path or path.startswith("/") or any(p in ("", ".", "..", ".git") for p in parts) or "\0" in path:
        raise HubError(400, f"Invalid path in repo: {path!r}")
    return path


@dataclass
class Entry:
    """One entry of a commit's tree; ``lfs`` is ``(sha256, size)`` for LFS pointer blobs."""

    path: str
    kind: str  # "file" | "directory"
    oid: str
    size: int
    lfs: tuple[str, int] | None = None


@dataclass
class Repo:
    repo_type: str
    repo_id: str
    git_dir: Path
    private: bool
    created_at: str
    lock: threading.RLock = field(default_factory=threading.RLock)

    @property
    def lfs_dir(self) -> Path:
        return self.git_dir / "lfs-objects"

    def lfs_path(self, oid: str) -> Path:
        return self.lfs_dir / oid[:2] / oid[2:4] / oid

    def git(self, *args: str, input: bytes | None = None, env: dict[str, str] | None = None) -> bytes:
        proc = subprocess.run(
            ["git", "--git-dir", str(self.git_dir), *args],
            input=input,
            capture_output=True,
            env={**_GIT_ENV, **(env or {})},
            check=False,
        )
        if proc.returncode != 0:
            raise HubError(500, f"git {args[0]} failed: {proc.stderr.decode(errors='replace').strip()}")
        return proc.stdout

    def rev_parse(self, ref: str) -> str | None:
        proc = subprocess.run(
            ["git", "--git-dir", str(self.git_dir), "rev-parse", "--verify", "--quiet", f"{ref}^{{commit}}"],
            capture_output=True,
            env=_GIT_ENV,
            check=False,
        )
        return proc.stdout.decode().strip() if proc.returncode == 0 else None


_GIT_ENV = {
    **{k: v for k, v in os.environ.items() if not k.startswith("GIT_")},
    "GIT_CONFIG_NOSYSTEM": "1",
    "GIT_CONFIG_GLOBAL": os.devnull,
    "GIT_AUTHOR_NAME": "test-hub",
    "GIT_AUTHOR_EMAIL": "hub@127.0.0.1",
    "GIT_COMMITTER_NAME": "test-hub",
    "GIT_COMMITTER_EMAIL": "hub@127.0.0.1",
    "LC_ALL": "C",
}


@dataclass
class Fault:
    """Scripted answers to requests matching ``method`` and ``path_regex``: a status each (None: serve)."""

    method: str
    path_regex: str
    plan: list[int | None]
    message: str


class HubServer:
    """The hub: state plus a ``ThreadingHTTPServer`` on 127.0.0.1 (``start``/``stop``)."""

    def __init__(self, storage: Path, token: str | None = None, user: str = "rowturn-ci"):
        self.storage = Path(storage)
        self.token = token or f"hf_test_{secrets.token_hex(16)}"
        self.user = user
        self.requests: list[tuple[str, str, int]] = []
        self._repos: dict[tuple[str, str], Repo] = {}
        self._faults: list[Fault] = []
        self._lock = threading.Lock()
        self._signing_key = secrets.token_bytes(32)
        self._tree_cache: dict[tuple[str, str], dict[str, Entry]] = {}
        self._httpd: ThreadingHTTPServer | None = None
        self._thread: threading.Thread | None = None
        self.endpoint = ""

    # -- lifecycle -------------------------------------------------------------------------------
    def start(self) -> HubServer:
        self.storage.mkdir(parents=True, exist_ok=True)
        handler = type("BoundHandler", (_Handler,), {"hub": self})
        self._httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self._httpd.daemon_threads = True
        self.endpoint = f"http://127.0.0.1:{self._httpd.server_address[1]}"
        self._thread = threading.Thread(target=self._httpd.serve_forever, name="test-hub", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        if self._httpd is not None:
            self._httpd.shutdown()
            self._httpd.server_close()
            self._thread.join(timeout=5)
            self._httpd = None

    def __enter__(self) -> HubServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- test helpers ----------------------------------------------------------------------------
    def fail_requests(
        self, method: str, path_regex: str, plan: list[int | None], message: str = "injected failure"
    ) -> None:
        """Answer the next matching requests per ``plan`` (a status to fail with, or None to serve)."""
        with self._lock:
            self._faults.append(Fault(method.upper(), path_regex, list(plan), message))

    def repo(self, repo_id: str, repo_type: str = "dataset") -> Repo | None:
        return self._repos.get((repo_type, repo_id))

    def git(self, repo_id: str, *args: str, repo_type: str = "dataset") -> str:
        """Run a read-only git command in a hub repo (for assertions)."""
        repo = self.repo(repo_id, repo_type)
        if repo is None:
            raise KeyError(repo_id)
        return repo.git(*args).decode()

    def refs(self, repo_id: str, repo_type: str = "dataset") -> dict[str, str]:
        """``{"refs/heads/main": sha, "refs/tags/v3.0": sha, ...}`` (tags peeled to commits)."""
        out = self.git(repo_id, "for-each-ref", "--format=%(refname) %(objectname) %(*objectname)")
        return {p[0]: (p[2] if len(p) > 2 else p[1]) for p in (line.split() for line in out.splitlines())}

    def read_file(self, repo_id: str, revision: str, path: str, repo_type: str = "dataset") -> bytes:
        """Content of ``path`` at ``revision``, LFS pointers resolved to the stored object."""
        repo = self.repo(repo_id, repo_type)
        entry = self._tree(repo, self._resolve(repo, revision)).get(path)
        if entry is None or entry.kind != "file":
            raise KeyError(path)
        return (
            repo.lfs_path(entry.lfs[0]).read_bytes() if entry.lfs else repo.git("cat-file", "blob", entry.oid)
        )

    # -- internals used by the handler -----------------------------------------------------------
    def take_fault(self, method: str, path: str) -> HubError | None:
        """The scripted error for this request, if a ``fail_requests`` plan says so."""
        with self._lock:
            for fault in self._faults:
                if fault.method == method and fault.plan and re.search(fault.path_regex, path):
                    status = fault.plan.pop(0)
                    return HubError(status, fault.message) if status else None
        return None

    def sign(self, repo: Repo, oid: str, size: int) -> str:
        msg = f"{repo.repo_type}/{repo.repo_id}/{oid}/{size}".encode()
        return hmac.new(self._signing_key, msg, hashlib.sha256).hexdigest()

    def repo_url(self, repo: Repo) -> str:
        return f"{self.endpoint}/{TYPE_PREFIX[repo.repo_type]}{repo.repo_id}"

    def create_repo(self, repo_type: str, repo_id: str, private: bool) -> tuple[Repo, bool]:
        with self._lock:
            if (repo_type, repo_id) in self._repos:
                return self._repos[(repo_type, repo_id)], False
            git_dir = self.storage / f"{repo_type}s" / f"{repo_id}.git"
            git_dir.parent.mkdir(parents=True, exist_ok=True)
            subprocess.run(
                ["git", "init", "--quiet", "--bare", "--initial-branch=main", str(git_dir)],
                check=True,
                env=_GIT_ENV,
            )
            repo = Repo(repo_type, repo_id, git_dir, private, _iso())
            self._repos[(repo_type, repo_id)] = repo
        self.commit(
            repo, "main", "initial commit", [("add", ".gitattributes", GITATTRIBUTES.encode())], new=True
        )
        return repo, True

    def delete_repo(self, repo: Repo) -> None:
        with self._lock:
            del self._repos[(repo.repo_type, repo.repo_id)]
        shutil.rmtree(repo.git_dir, ignore_errors=True)

    def _resolve(self, repo: Repo, revision: str) -> str:
        if re.fullmatch(r"[0-9a-f]{40}", revision):
            commit = repo.rev_parse(revision)
        elif _REF_NAME.fullmatch(revision) and ".." not in revision and not revision.endswith(".lock"):
            commit = repo.rev_parse(f"refs/heads/{revision}") or repo.rev_parse(f"refs/tags/{revision}")
        else:
            commit = None
        if commit is None:
            raise HubError(404, f"Invalid rev id: {revision}", "RevisionNotFound")
        return commit

    def _tree(self, repo: Repo, commit: str) -> dict[str, Entry]:
        key = (str(repo.git_dir), commit)
        if key in self._tree_cache:
            return self._tree_cache[key]
        entries: dict[str, Entry] = {}
        small: list[Entry] = []
        for rec in repo.git("ls-tree", "-r", "-t", "-l", "-z", commit).split(b"\0"):
            if not rec:
                continue
            meta, path = rec.decode().split("\t", 1)
            _mode, kind, oid, size = meta.split()
            entry = Entry(
                path, "directory" if kind == "tree" else "file", oid, 0 if size == "-" else int(size)
            )
            entries[path] = entry
            if entry.kind == "file" and entry.size <= 512:
                small.append(entry)
        if small:
            out = repo.git("cat-file", "--batch", input="".join(f"{e.oid}\n" for e in small).encode())
            pos = 0
            for entry in small:
                header_end = out.index(b"\n", pos)
                size = int(out[pos:header_end].split()[2])
                entry.lfs = parse_lfs_pointer(out[header_end + 1 : header_end + 1 + size])
                pos = header_end + 1 + size + 1
        self._tree_cache[key] = entries
        return entries

    def commit(
        self,
        repo: Repo,
        branch: str,
        message: str,
        ops: list[tuple[str, str, Any]],
        parent_commit: str | None = None,
        new: bool = False,
    ) -> str:
        """Apply ``ops`` on top of ``branch`` and advance it atomically (compare-and-swap on the ref).

        Ops: ``("add", path, bytes)``, ``("lfs", path, (oid, size))``, ``("delete", path, None)``,
        ``("delete_folder", path, None)``.
        """
        with repo.lock, tempfile.TemporaryDirectory() as tmp:
            parent = None if new else repo.rev_parse(f"refs/heads/{branch}")
            if parent is None and not new:
                raise HubError(404, f"Invalid rev id: {branch}", "RevisionNotFound")
            if parent_commit is not None and parent_commit != parent:
                raise HubError(
                    412, f"A commit has happened since {parent_commit}. Please refresh and try again."
                )
            env = {"GIT_INDEX_FILE": str(Path(tmp) / "index")}
            if parent:
                repo.git("read-tree", parent, env=env)
            present = set(repo.git("ls-files", "-z", env=env).decode().split("\0")) - {""}
            blob_files, index_lines = [], []
            for i, (kind, path, payload) in enumerate(ops):
                if kind in ("add", "lfs"):
                    content = lfs_pointer(*payload) if kind == "lfs" else payload
                    blob = Path(tmp) / f"blob{i}"
                    blob.write_bytes(content)
                    blob_files.append((blob, path))
                elif kind == "delete":
                    if path not in present:
                        raise HubError(404, f"A file with this name doesn't exist: {path}", "EntryNotFound")
                    index_lines.append(f"0 {ZERO_OID}\t{path}")
                else:
                    doomed = [p for p in present if p.startswith(path.rstrip("/") + "/")]
                    if not doomed:
                        raise HubError(404, f"A folder with this name doesn't exist: {path}", "EntryNotFound")
                    index_lines += [f"0 {ZERO_OID}\t{p}" for p in doomed]
            if blob_files:
                stdin = "".join(f"{b}\n" for b, _ in blob_files).encode()
                oids = repo.git("hash-object", "-w", "--stdin-paths", input=stdin).decode().split()
                index_lines += [
                    f"100644 {oid}\t{path}" for oid, (_, path) in zip(oids, blob_files, strict=True)
                ]
            if index_lines:
                stdin = "".join(f"{line}\n" for line in index_lines).encode()
                try:
                    repo.git("update-index", "--add", "--index-info", input=stdin, env=env)
                except HubError as err:  # e.g. a file where the tree has a folder
                    raise HubError(400, err.message) from None
            tree = repo.git("write-tree", env=env).decode().strip()
            args = ["commit-tree", tree, "-m", message] + (["-p", parent] if parent else [])
            commit = repo.git(*args).decode().strip()
            repo.git("update-ref", f"refs/heads/{branch}", commit, parent or ZERO_OID)
            return commit


class _Handler(BaseHTTPRequestHandler):
    hub: HubServer
    protocol_version = "HTTP/1.1"
    server_version = "test-hub/1.0"

    # -- plumbing --------------------------------------------------------------------------------
    def log_message(self, format: str, *args: Any) -> None:  # silence stderr access log
        pass

    def do_GET(self) -> None:
        self._dispatch("GET")

    def do_HEAD(self) -> None:
        self._dispatch("HEAD")

    def do_POST(self) -> None:
        self._dispatch("POST")

    def do_PUT(self) -> None:
        self._dispatch("PUT")

    def do_DELETE(self) -> None:
        self._dispatch("DELETE")

    def _dispatch(self, method: str) -> None:
        url = urlsplit(self.path)
        self.query = {k: v[-1] for k, v in parse_qs(url.query).items()}
        self._body_read = False
        status = 500
        try:
            self._authenticate()
            if fault := self.hub.take_fault(method, url.path):
                raise fault
            for route_method, pattern, handler in _ROUTES:
                if method in route_method and (m := re.fullmatch(pattern, url.path)):
                    status = handler(self, **{k: unquote(v) if v else v for k, v in m.groupdict().items()})
                    break
            else:
                raise HubError(404, f"no route for {method} {url.path}")
        except HubError as err:
            status = err.status
            headers = {"X-Error-Message": re.sub(r"[\r\n]+", " ", err.message)[:500]}
            if err.code:
                headers["X-Error-Code"] = err.code
            if not self._body_read:  # unread body: this connection cannot be reused
                headers["Connection"] = "close"
            self._send(status, {"error": err.message, **err.extra}, headers)
        except Exception as err:  # a server bug: answer 500 with the reason instead of hanging the client
            status = 500
            with contextlib.suppress(OSError):
                self._send(
                    500, {"error": f"internal error: {type(err).__name__}: {err}"}, {"Connection": "close"}
                )
        finally:
            self.hub.requests.append((method, url.path, status))

    def _send(self, status: int, body: Any = None, headers: dict[str, str] | None = None) -> int:
        if isinstance(body, bytes):
            data, ctype = body, "application/octet-stream"
        else:
            data, ctype = json.dumps(body).encode(), "application/json; charset=utf-8"
        self.send_response(status)
        self.send_header("Content-Type", (headers or {}).pop("Content-Type", ctype))
        self.send_header("Content-Length", str(len(data)))
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)
        return status

    def _read_body(self) -> bytes:
        self._body_read = True
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            return b"".join(self._iter_chunked())
        return self.rfile.read(int(self.headers.get("Content-Length") or 0))

    def _iter_chunked(self) -> Iterator[bytes]:
        while True:
            size = int(self.rfile.readline().split(b";")[0].strip(), 16)
            if size == 0:
                while self.rfile.readline() not in (b"\r\n", b"\n", b""):
                    pass
                return
            yield self.rfile.read(size)
            self.rfile.readline()

    def _iter_body(self) -> Iterator[bytes]:
        self._body_read = True
        if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
            yield from self._iter_chunked()
            return
        remaining = int(self.headers.get("Content-Length") or 0)
        while remaining > 0:
            chunk = self.rfile.read(min(remaining, 1 << 20))
            if not chunk:
                raise HubError(400, "Truncated request body")
            remaining -= len(chunk)
            yield chunk

    def _json(self) -> Any:
        try:
            return json.loads(self._read_body() or b"{}")
        except json.JSONDecodeError as err:
            raise HubError(400, f"Invalid JSON body: {err}") from None

    def _authenticate(self) -> None:
        auth = self.headers.get("Authorization")
        self.authenticated = False
        if auth is None:
            return
        if not hmac.compare_digest(auth.encode(), f"Bearer {self.hub.token}".encode()):
            raise HubError(401, "Invalid credentials in Authorization header")
        self.authenticated = True

    def _require_auth(self) -> None:
        if not self.authenticated:
            raise HubError(401, "You must be authenticated to access this resource. Please provide a token.")

    def _repo(self, t: str | None, ns: str, name: str, *, write: bool = False) -> Repo:
        repo_type = {"models": "model", "datasets": "dataset", "spaces": "space", None: "model"}[t]
        if write:
            self._require_auth()
        repo = self.hub.repo(f"{ns}/{name}", repo_type)
        if repo is None or (repo.private and not self.authenticated):
            status = 401 if not self.authenticated else 404
            raise HubError(status, "Repository not found", "RepoNotFound")
        return repo

    def _entries(self, repo: Repo, revision: str) -> tuple[str, dict[str, Entry]]:
        commit = self.hub._resolve(repo, revision)
        return commit, self.hub._tree(repo, commit)

    # -- routes ----------------------------------------------------------------------------------
    def whoami(self) -> int:
        self._require_auth()
        return self._send(
            200, {"type": "user", "name": self.hub.user, "orgs": [], "auth": {"type": "access_token"}}
        )

    def create_repo(self) -> int:
        self._require_auth()
        body = self._json()
        repo_type = body.get("type") or "model"
        name, ns = body.get("name"), body.get("organization") or self.hub.user
        if repo_type not in TYPE_PREFIX or not isinstance(name, str) or not _REPO_NAME.fullmatch(name):
            raise HubError(400, f"Invalid repo name or type: {name!r} ({repo_type!r})")
        if not _REPO_NAME.fullmatch(ns):
            raise HubError(400, f"Invalid namespace: {ns!r}")
        private = body.get("visibility") == "private" or body.get("private") is True
        repo, created = self.hub.create_repo(repo_type, f"{ns}/{name}", private)
        url = self.hub.repo_url(repo)
        if not created:
            raise HubError(409, f"You already created this {repo_type} repo", extra={"url": url})
        return self._send(200, {"url": url, "name": repo.repo_id, "id": repo.repo_id})

    def delete_repo(self) -> int:
        self._require_auth()
        body = self._json()
        repo_type = body.get("type") or "model"
        repo = self.hub.repo(f"{body.get('organization') or self.hub.user}/{body.get('name')}", repo_type)
        if repo is None:
            raise HubError(404, "Repository not found", "RepoNotFound")
        self.hub.delete_repo(repo)
        return self._send(200, {})

    def validate_yaml(self) -> int:
        body = self._json()
        content = body.get("content")
        if not isinstance(content, str):
            raise HubError(400, "Missing 'content'")
        errors = []
        m = re.match(r"^---\r?\n(.*?)\r?\n---\r?\n", content, re.S)
        if m:
            try:
                meta = yaml.safe_load(m[1])
            except yaml.YAMLError as err:
                meta, errors = None, [{"message": f"Invalid YAML in metadata: {err}"}]
            if meta is not None and not isinstance(meta, dict):
                errors.append({"message": "Metadata must be a YAML mapping"})
            elif (
                isinstance(meta, dict)
                and "tags" in meta
                and not (isinstance(meta["tags"], list) and all(isinstance(t, str) for t in meta["tags"]))
            ):
                errors.append({"message": '"tags" must be an array of strings'})
        if errors:
            return self._send(400, {"errors": errors, "warnings": []})
        warnings = [] if m else [{"message": "empty or missing yaml metadata in repo card"}]
        return self._send(200, {"errors": [], "warnings": warnings})

    def repo_info(self, t: str, ns: str, name: str, rev: str | None = None) -> int:
        repo = self._repo(t, ns, name)
        commit, entries = self._entries(repo, rev or "main")
        blobs = self.query.get("blobs", "").lower() in ("1", "true")
        siblings = []
        for e in entries.values():
            if e.kind != "file":
                continue
            sib: dict[str, Any] = {"rfilename": e.path}
            if blobs:
                sib |= {"size": e.lfs[1] if e.lfs else e.size, "blobId": e.oid}
                if e.lfs:
                    sib["lfs"] = {"sha256": e.lfs[0], "size": e.lfs[1], "pointerSize": e.size}
            siblings.append(sib)
        ns_, _ = repo.repo_id.split("/")
        info = {
            "_id": hashlib.sha1(repo.repo_id.encode()).hexdigest()[:24],
            "id": repo.repo_id,
            "author": ns_,
            "sha": commit,
            "private": repo.private,
            "gated": False,
            "disabled": False,
            "createdAt": repo.created_at,
            "lastModified": _iso(int(repo.git("show", "-s", "--format=%ct", commit))),
            "tags": [],
            "downloads": 0,
            "likes": 0,
            "siblings": siblings,
        }
        return self._send(200, info)

    def refs(self, t: str, ns: str, name: str) -> int:
        repo = self._repo(t, ns, name)
        out = repo.git(
            "for-each-ref", "--format=%(refname) %(objectname) %(*objectname)", "refs/heads", "refs/tags"
        )
        result: dict[str, list] = {"branches": [], "tags": [], "converts": [], "pullRequests": []}
        for line in out.decode().splitlines():
            ref, *oids = line.split()
            kind, short = ("branches", ref[11:]) if ref.startswith("refs/heads/") else ("tags", ref[10:])
            result[kind].append({"name": short, "ref": ref, "targetCommit": oids[-1]})
        return self._send(200, result)

    def tree(self, t: str, ns: str, name: str, rev: str, path: str | None = None) -> int:
        repo = self._repo(t, ns, name)
        _, entries = self._entries(repo, rev)
        prefix = (path or "").strip("/")
        if prefix and (prefix not in entries or entries[prefix].kind != "directory"):
            raise HubError(404, f"{prefix} does not exist on {rev}", "EntryNotFound")
        recursive = self.query.get("recursive", "").lower() in ("1", "true")
        items = []
        for e in entries.values():
            rel = e.path[len(prefix) + 1 :] if prefix else e.path
            if (prefix and not e.path.startswith(prefix + "/")) or (not recursive and "/" in rel):
                continue
            item: dict[str, Any] = {"type": e.kind, "oid": e.oid, "size": e.lfs[1] if e.lfs else e.size}
            if e.lfs:
                item["lfs"] = {"oid": e.lfs[0], "size": e.lfs[1], "pointerSize": e.size}
            items.append(item | {"path": e.path})
        return self._send(200, items)

    def commits(self, t: str, ns: str, name: str, rev: str) -> int:
        repo = self._repo(t, ns, name)
        commit = self.hub._resolve(repo, rev)
        out = repo.git("log", "--format=%H%x00%an%x00%ct%x00%s%x00%B%x1e", commit).decode()
        items = []
        for rec in filter(None, (r.strip("\n") for r in out.split("\x1e"))):
            oid, author, date, title, message = rec.split("\0", 4)
            items.append(
                {
                    "id": oid,
                    "authors": [{"user": author}],
                    "date": _iso(int(date)),
                    "title": title,
                    "message": message,
                }
            )
        return self._send(200, items)

    def preupload(self, t: str, ns: str, name: str, rev: str) -> int:
        repo = self._repo(t, ns, name, write=True)
        if self.query.get("create_pr"):
            raise HubError(400, "Pull requests are not supported by this hub")
        _, entries = self._entries(repo, rev)
        files = []
        for f in self._json().get("files", []):
            path = _check_path(f["path"])
            sample = base64.b64decode(f.get("sample", ""))
            lfs = f.get("size", 0) >= LFS_THRESHOLD or path.endswith(BINARY_SUFFIXES) or b"\0" in sample
            info: dict[str, Any] = {
                "path": path,
                "uploadMode": "lfs" if lfs else "regular",
                "shouldIgnore": False,
            }
            existing = entries.get(path)
            if existing is not None and existing.kind == "file":
                info["oid"] = existing.lfs[0] if existing.lfs else existing.oid
            files.append(info)
        return self._send(200, {"files": files, "commitOid": None})

    def lfs_batch(self, t: str | None, ns: str, name: str) -> int:
        repo = self._repo(t, ns, name, write=True)
        body = self._json()
        if body.get("operation") != "upload":
            raise HubError(422, "Only the 'upload' LFS operation is supported")
        if "basic" not in body.get("transfers", ["basic"]):
            raise HubError(422, "Only the 'basic' LFS transfer is supported")
        objects = []
        for obj in body.get("objects", []):
            oid, size = obj.get("oid"), obj.get("size")
            if not (isinstance(oid, str) and re.fullmatch(r"[0-9a-f]{64}", oid) and isinstance(size, int)):
                objects.append(
                    {"oid": oid, "size": size, "error": {"code": 422, "message": "Invalid oid or size"}}
                )
                continue
            stored = repo.lfs_path(oid)
            item: dict[str, Any] = {"oid": oid, "size": size, "authenticated": True}
            if not (stored.is_file() and stored.stat().st_size == size):
                base = f"{self.hub.endpoint}/_lfs/{repo.repo_type}/{repo.repo_id}/{oid}"
                item["actions"] = {
                    "upload": {"href": f"{base}?size={size}&sig={self.hub.sign(repo, oid, size)}"},
                    "verify": {"href": f"{base}/verify"},
                }
            objects.append(item)
        headers = {"Content-Type": "application/vnd.git-lfs+json"}
        return self._send(200, {"transfer": "basic", "objects": objects, "hash_algo": "sha256"}, headers)

    def lfs_upload(self, rt: str, ns: str, name: str, oid: str) -> int:
        repo = self.hub.repo(f"{ns}/{name}", rt)
        size = int(self.query["size"]) if self.query.get("size", "").isdigit() else -1
        sig = self.query.get("sig", "")
        if repo is None or not hmac.compare_digest(sig, self.hub.sign(repo, oid, size)):
            raise HubError(403, "Invalid or missing upload signature")
        target = repo.lfs_path(oid)
        target.parent.mkdir(parents=True, exist_ok=True)
        digest, received = hashlib.sha256(), 0
        with tempfile.NamedTemporaryFile(dir=target.parent, delete=False) as tmp:
            try:
                for chunk in self._iter_body():
                    digest.update(chunk)
                    received += len(chunk)
                    tmp.write(chunk)
                tmp.close()
                if received != size:
                    raise HubError(400, f"Size mismatch for {oid}: announced {size}, received {received}")
                if digest.hexdigest() != oid:
                    raise HubError(400, f"SHA256 mismatch: announced {oid}, received {digest.hexdigest()}")
                os.replace(tmp.name, target)
            finally:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(tmp.name)
        return self._send(200, {})

    def lfs_verify(self, rt: str, ns: str, name: str, oid: str) -> int:
        self._require_auth()
        repo = self.hub.repo(f"{ns}/{name}", rt)
        body = self._json()
        stored = repo.lfs_path(oid) if repo else None
        if stored is None or body.get("oid") != oid or not stored.is_file():
            raise HubError(404, f"LFS object {oid} not found")
        if stored.stat().st_size != body.get("size"):
            raise HubError(422, f"LFS object {oid} has size {stored.stat().st_size}, not {body.get('size')}")
        return self._send(200, {"success": True})

    def commit(self, t: str, ns: str, name: str, rev: str) -> int:
        repo = self._repo(t, ns, name, write=True)
        if self.query.get("create_pr"):
            raise HubError(400, "Pull requests are not supported by this hub")
        try:
            lines = [json.loads(line) for line in self._read_body().splitlines() if line.strip()]
        except json.JSONDecodeError as err:
            raise HubError(400, f"Invalid NDJSON commit payload: {err}") from None
        if not lines or lines[0].get("key") != "header":
            raise HubError(400, "The first line of a commit payload must be its header")
        header = lines[0]["value"]
        ops: list[tuple[str, str, Any]] = []
        for item in lines[1:]:
            key, value = item.get("key"), item.get("value", {})
            path = _check_path(value.get("path", ""))
            if key == "file":
                try:
                    content = base64.b64decode(value.get("content", ""), validate=True)
                except ValueError:
                    raise HubError(400, f"Invalid base64 content for {path}") from None
                if len(content) >= LFS_THRESHOLD or b"\0" in content:
                    raise HubError(400, f"Your push was rejected: {path} is binary or large; use LFS")
                ops.append(("add", path, content))
            elif key == "lfsFile":
                oid, stored = value.get("oid", ""), None
                if re.fullmatch(r"[0-9a-f]{64}", oid) and (p := repo.lfs_path(oid)).is_file():
                    stored = p.stat().st_size
                if stored is None:
                    raise HubError(422, f"LFS object {oid} for {path} was never uploaded")
                if value.get("size", stored) != stored:
                    raise HubError(422, f"LFS object {oid} for {path} has size {stored}, not {value['size']}")
                ops.append(("lfs", path, (oid, stored)))
            elif key in ("deletedFile", "deletedFolder"):
                ops.append(("delete" if key == "deletedFile" else "delete_folder", path, None))
            else:
                raise HubError(400, f"Unknown commit operation: {key!r}")
        message = header.get("summary") or "Upload files"
        if header.get("description"):
            message += "\n\n" + header["description"]
        if not _REF_NAME.fullmatch(rev) or repo.rev_parse(f"refs/heads/{rev}") is None:
            raise HubError(404, f"Invalid rev id: {rev} is not a branch", "RevisionNotFound")
        oid = self.hub.commit(repo, rev, message, ops, parent_commit=header.get("parentCommit"))
        url = f"{self.hub.repo_url(repo)}/commit/{oid}"
        return self._send(200, {"success": True, "commitOid": oid, "commitUrl": url, "pullRequestUrl": None})

    def _check_ref_name(self, name: str) -> None:
        if (
            not _REF_NAME.fullmatch(name)
            or ".." in name
            or name.endswith(".lock")
            or re.fullmatch(r"[0-9a-f]{40}", name)
        ):
            raise HubError(400, f"Invalid reference name: {name!r}")

    def create_branch(self, t: str, ns: str, name: str, branch: str) -> int:
        repo = self._repo(t, ns, name, write=True)
        self._check_ref_name(branch)
        start = self.hub._resolve(repo, self._json().get("startingPoint") or "main")
        with repo.lock:
            if repo.rev_parse(f"refs/heads/{branch}"):
                raise HubError(409, f"Reference already exists: refs/heads/{branch}")
            repo.git("update-ref", f"refs/heads/{branch}", start, ZERO_OID)
        return self._send(200, {})

    def delete_branch(self, t: str, ns: str, name: str, branch: str) -> int:
        repo = self._repo(t, ns, name, write=True)
        if branch == "main":
            raise HubError(403, "Cannot delete the default branch")
        with repo.lock:
            if not repo.rev_parse(f"refs/heads/{branch}"):
                raise HubError(404, f"Invalid rev id: {branch}", "RevisionNotFound")
            repo.git("update-ref", "-d", f"refs/heads/{branch}")
        return self._send(200, {})

    def create_tag(self, t: str, ns: str, name: str, rev: str) -> int:
        repo = self._repo(t, ns, name, write=True)
        body = self._json()
        tag = body.get("tag", "")
        self._check_ref_name(tag)
        commit = self.hub._resolve(repo, rev)
        with repo.lock:
            if repo.rev_parse(f"refs/tags/{tag}"):
                raise HubError(409, f"Tag {tag} already exists")
            if body.get("message"):
                repo.git("tag", "-a", tag, commit, "-m", body["message"])
            else:
                repo.git("update-ref", f"refs/tags/{tag}", commit, ZERO_OID)
        return self._send(200, {"name": tag, "ref": f"refs/tags/{tag}", "targetCommit": commit})

    def delete_tag(self, t: str, ns: str, name: str, rev: str) -> int:
        repo = self._repo(t, ns, name, write=True)
        with repo.lock:
            if not _REF_NAME.fullmatch(rev) or not repo.rev_parse(f"refs/tags/{rev}"):
                raise HubError(404, f"Invalid rev id: {rev}", "RevisionNotFound")
            repo.git("update-ref", "-d", f"refs/tags/{rev}")
        return self._send(200, {})

    def settings(self, t: str, ns: str, name: str) -> int:
        repo = self._repo(t, ns, name, write=True)
        body = self._json()
        if "private" in body:
            repo.private = bool(body["private"])
        if "visibility" in body:
            repo.private = body["visibility"] == "private"
        return self._send(200, {"private": repo.private})

    def no_xet(self, **_: str) -> int:
        raise HubError(404, "Xet is not supported by this test hub: set HF_HUB_DISABLE_XET=1")

    def resolve(self, t: str | None, ns: str, name: str, rev: str, path: str) -> int:
        repo = self._repo(t, ns, name)
        commit, entries = self._entries(repo, rev)
        entry = entries.get(path)
        if entry is None or entry.kind != "file":
            raise HubError(404, f"Entry not found: {path}", "EntryNotFound")
        if entry.lfs:
            data = repo.lfs_path(entry.lfs[0]).read_bytes()
        else:
            data = repo.git("cat-file", "blob", entry.oid)
        etag = entry.lfs[0] if entry.lfs else entry.oid
        headers = {"X-Repo-Commit": commit, "ETag": f'"{etag}"', "Accept-Ranges": "bytes"}
        if entry.lfs:
            headers |= {"X-Linked-Etag": f'"{entry.lfs[0]}"', "X-Linked-Size": str(entry.lfs[1])}
        status = 200
        if (
            rng := re.fullmatch(r"bytes=(\d+)-(\d*)", self.headers.get("Range", ""))
        ) and self.command == "GET":
            start, end = int(rng[1]), int(rng[2]) if rng[2] else len(data) - 1
            if start >= len(data):
                raise HubError(416, "Requested range not satisfiable")
            headers["Content-Range"] = f"bytes {start}-{min(end, len(data) - 1)}/{len(data)}"
            data, status = data[start : end + 1], 206
        return self._send(status, data, headers)


_ROUTES: list[tuple[tuple[str, ...], str, Callable[..., int]]] = [
    (("GET",), r"/api/whoami-v2", _Handler.whoami),
    (("POST",), r"/api/repos/create", _Handler.create_repo),
    (("DELETE",), r"/api/repos/delete", _Handler.delete_repo),
    (("POST",), r"/api/validate-yaml", _Handler.validate_yaml),
    (("GET",), rf"{_API_REPO}(?:/revision/(?P<rev>{_SEG}))?", _Handler.repo_info),
    (("GET",), rf"{_API_REPO}/refs", _Handler.refs),
    (("GET",), rf"{_API_REPO}/tree/(?P<rev>{_SEG})(?:/(?P<path>.+))?", _Handler.tree),
    (("GET",), rf"{_API_REPO}/commits/(?P<rev>{_SEG})", _Handler.commits),
    (("POST",), rf"{_API_REPO}/preupload/(?P<rev>{_SEG})", _Handler.preupload),
    (("POST",), rf"{_API_REPO}/commit/(?P<rev>{_SEG})", _Handler.commit),
    (("POST",), rf"{_API_REPO}/branch/(?P<branch>{_SEG})", _Handler.create_branch),
    (("DELETE",), rf"{_API_REPO}/branch/(?P<branch>{_SEG})", _Handler.delete_branch),
    (("POST",), rf"{_API_REPO}/tag/(?P<rev>{_SEG})", _Handler.create_tag),
    (("DELETE",), rf"{_API_REPO}/tag/(?P<rev>{_SEG})", _Handler.delete_tag),
    (("PUT",), rf"{_API_REPO}/settings", _Handler.settings),
    (("GET", "POST"), rf"{_API_REPO}/xet-(?:read|write)-token/.*", _Handler.no_xet),
    (("POST",), rf"{_FILE_REPO}\.git/info/lfs/objects/batch", _Handler.lfs_batch),
    (("PUT",), rf"{_LFS_OBJECT}", _Handler.lfs_upload),
    (("POST",), rf"{_LFS_OBJECT}/verify", _Handler.lfs_verify),
    (("GET", "HEAD"), rf"{_FILE_REPO}/resolve/(?P<rev>{_SEG})/(?P<path>.+)", _Handler.resolve),
]  # fmt: skip
