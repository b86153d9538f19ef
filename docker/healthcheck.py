"""The image's HEALTHCHECK: exit 0 when the server in this container answers /readyz with 200.

It reads the server's own COBRA_ variables, so it follows the configuration:

- ``COBRA_HTTP_PORT`` (default 8000) and ``COBRA_HOST`` (a wildcard address means this
  container's loopback);
- ``COBRA_TLS_CERT``: when set, the REST port speaks only TLS, so the probe uses HTTPS and
  trusts exactly the configured certificate (chain). The host name is not checked: the
  probe dials loopback, which a real certificate does not name, and the certificate
  itself is the trust anchor;
- ``COBRA_API_KEYS`` needs nothing here: ``/readyz`` is open (see ``server/rest.py``).

Standard library only: the runtime image has Python and the service's venv, no curl.
"""

from __future__ import annotations

import os
import ssl
import sys
import urllib.error
import urllib.request
from collections.abc import Mapping

TIMEOUT_S = 4.0
WILDCARDS = {"": "127.0.0.1", "0.0.0.0": "127.0.0.1", "::": "::1"}


def target(env: Mapping[str, str]) -> str:
    """The URL of this container's /readyz under the given environment."""
    host = env.get("COBRA_HOST", "0.0.0.0").strip()
    host = WILDCARDS.get(host, host)
    if ":" in host:
        host = f"[{host}]"
    port = int(env.get("COBRA_HTTP_PORT", "8000"))
    scheme = "https" if env.get("COBRA_TLS_CERT") else "http"
    return f"{scheme}://{host}:{port}/readyz"


def tls_context(cert_file: str) -> ssl.SSLContext:
    """Verify the server against its own certificate file, whatever names it carries."""
    context = ssl.create_default_context(cafile=cert_file)
    context.check_hostname = False
    # a leaf (or intermediate) from the file may be the trust anchor, not only a root
    context.verify_flags |= ssl.VERIFY_X509_PARTIAL_CHAIN
    return context


def probe(env: Mapping[str, str]) -> tuple[bool, str]:
    url = target(env)
    cert = env.get("COBRA_TLS_CERT")
    context = tls_context(cert) if cert else None
    try:
        with urllib.request.urlopen(url, timeout=TIMEOUT_S, context=context) as response:
            return response.status == 200, f"{url}: {response.status}"
    except urllib.error.HTTPError as exc:  # 503 while starting or draining
        return False, f"{url}: {exc.code} {exc.read(200)!r}"
    except (OSError, ValueError) as exc:
        return False, f"{url}: {exc}"


def main() -> int:
    ok, detail = probe(os.environ)
    print(detail, file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
