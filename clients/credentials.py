"""A secure deployment's folder: a certificate authority, the router's and each identity's TLS
certificate (made with the `openssl` command, EC P-256), each identity's password, and the
zenoh configuration of the router and of every identity (`services.access`).

`write_deployment` keeps what the folder already holds (the authority, certificates and
passwords of known identities) and adds what is missing, so a person's critic is added by
running it again with one more identity and restarting the router (zenoh's access control is
read when the router starts).
"""

from __future__ import annotations

import json
import os
import secrets
import subprocess
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from services.access import Identity, client_config, router_config

#: days the generated certificates are valid
VALID_DAYS: int = 365
#: file of `user:password` lines the router reads
CREDENTIALS = "credentials.txt"


@dataclass(frozen=True)
class Deployment:
    """Where a secure deployment's files are."""

    folder: Path
    #: the router's configuration
    router: Path
    #: each identity's configuration, by user name
    clients: dict[str, Path]


def _openssl(*args: str) -> None:
    done = subprocess.run(["openssl", *args], capture_output=True, text=True, check=False)
    if done.returncode:
        raise RuntimeError(f"openssl {args[0]} failed: {done.stderr.strip()[-400:]}")


def _private(path: Path) -> None:
    os.chmod(path, 0o600)


def _authority(folder: Path) -> tuple[Path, Path]:
    """The deployment's certificate authority (made once)."""
    pem, key = folder / "ca.pem", folder / "ca.key"
    if not pem.exists():
        _openssl(
            *("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes"),
            *("-keyout", str(key), "-out", str(pem), "-days", str(VALID_DAYS)),
            *("-subj", "/CN=blind deployment CA", "-addext", "basicConstraints=critical,CA:TRUE"),
            *("-addext", "keyUsage=critical,keyCertSign,cRLSign"),
        )
        _private(key)
    return pem, key


def _certificate(
    folder: Path, name: str, common_name: str, ca: tuple[Path, Path], hosts: Sequence[str] = ()
) -> tuple[Path, Path]:
    """A certificate signed by the authority: for a client (`hosts` empty) or for the router
    (its host names and addresses as subject alternative names)."""
    pem, key = folder / f"{name}.pem", folder / f"{name}.key"
    if pem.exists():
        return pem, key
    request, extensions = folder / f"{name}.csr", folder / f"{name}.ext"
    _openssl(
        *("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes"),
        *("-keyout", str(key), "-out", str(request), "-subj", f"/CN={common_name}"),
    )
    _private(key)
    usage = "serverAuth" if hosts else "clientAuth"
    names = [f"IP:{h}" if h.replace(".", "").isdigit() else f"DNS:{h}" for h in hosts]
    lines = ["basicConstraints=critical,CA:FALSE", f"extendedKeyUsage={usage}"]
    lines += [f"subjectAltName={','.join(names or [f'DNS:{common_name}'])}"]
    extensions.write_text("\n".join(lines) + "\n")
    _openssl(
        *("x509", "-req", "-in", str(request), "-CA", str(ca[0]), "-CAkey", str(ca[1])),
        *(
            "-CAcreateserial",
            "-out",
            str(pem),
            "-days",
            str(VALID_DAYS),
            "-extfile",
            str(extensions),
        ),
    )
    request.unlink()
    extensions.unlink()
    return pem, key


def _passwords(path: Path, users: Sequence[str]) -> dict[str, str]:
    """Each user's password: those in the credentials file, new random ones for the rest."""
    known = {}
    if path.exists():
        for line in path.read_text().splitlines():
            user, sep, password = line.partition(":")
            if sep:
                known[user] = password
    out = {user: known.get(user) or secrets.token_urlsafe(18) for user in users}
    path.write_text("".join(f"{u}:{p}\n" for u, p in sorted({**known, **out}.items())))
    _private(path)
    return out


def write_deployment(
    folder: Path,
    identities: Sequence[Identity],
    endpoint: str,
    hosts: Sequence[str],
    prefix: str = "blind",
) -> Deployment:
    """Write (or complete) a secure deployment for the identities in folder."""
    folder.mkdir(parents=True, exist_ok=True)
    users = [who.user for who in identities]
    if len(set(users)) != len(users):
        raise ValueError(f"identities must be distinct, got {users}")
    ca = _authority(folder)
    router = _certificate(folder, "router", hosts[0], ca, hosts)
    passwords = _passwords(folder / CREDENTIALS, users)
    path = folder / "router.json5"
    credentials = str(folder / CREDENTIALS)
    config = router_config(prefix, identities, endpoint, str(ca[0]), *map(str, router), credentials)
    path.write_text(json.dumps(config, indent=1))
    clients = {}
    for who in identities:
        cert = _certificate(folder, who.user, who.user, ca)
        clients[who.user] = folder / f"{who.user}.json5"
        body = client_config(who, passwords[who.user], endpoint, str(ca[0]), *map(str, cert))
        clients[who.user].write_text(json.dumps(body, indent=1))
        _private(clients[who.user])
    return Deployment(folder, path, clients)
