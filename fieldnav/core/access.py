"""Who may say what on the bus: credentials per role and the router's access rules,
both derived from the tables (topic table ``topics.py``, process table ``processes.py``).

Security is Zenoh's own (configured through its JSON5 config in ``bus.zenoh_config``):

- TLS with mutual authentication: one CA, one certificate per role whose common name
  is the role; the router listens on ``tls/...`` only.
- user/password authentication (``usrpwd``): the username is the role, the router
  holds the dictionary of every role's password.
- access control on the router, default deny: a subject per role (certificate common
  name AND username), and per role an ``allow`` rule for exactly the keys the topic
  table lets it publish or subscribe. Nothing else passes.

The key folder (``fieldnav keys init DIR``) holds, mode 0600 in a 0700 folder:
``ca.pem``, ``ca.key``, ``<role>.pem``, ``<role>.key``, ``<role>.password`` and the
router's ``passwords.txt`` (``user:password`` lines).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from fieldnav.core.keys import ALIVE
from fieldnav.core.processes import PROCESS_KINDS
from fieldnav.core.topics import OBSERVER, OPERATOR, TOPICS, Topic

ROUTER = "router"
# Every role the two tables name: each process kind's, and every publisher and subscriber of a topic
# (operator, observer, the launcher reporting on its children).
ROLES: tuple[str, ...] = tuple(dict.fromkeys([k.role for k in PROCESS_KINDS] + [OPERATOR, OBSERVER]
                                             + [r for t in TOPICS for r in t.publishers + t.subscribers]))

# Liveliness carries no data, only "this process is alive"; every authenticated role
# may declare and watch tokens (the supervisor's status builds on them).
LIVELINESS_MESSAGES = ("liveliness_token", "liveliness_query", "declare_liveliness_subscriber")


class KeysError(RuntimeError):
    """A key folder is missing a file or has unsafe permissions; the message names the file."""


@dataclass(frozen=True)
class Credentials:
    """What one process presents: its role's certificate and key, the CA, its password."""

    role: str
    keys_dir: Path

    def path(self, suffix: str) -> Path:
        return self.keys_dir / f"{self.role}{suffix}"

    @property
    def ca(self) -> Path:
        return self.keys_dir / "ca.pem"

    @property
    def certificate(self) -> Path:
        return self.path(".pem")

    @property
    def private_key(self) -> Path:
        return self.path(".key")

    @property
    def dictionary(self) -> Path:
        return self.keys_dir / "passwords.txt"

    def password(self) -> str:
        return self._read(self.path(".password")).strip()

    def check(self) -> None:
        """A clear error before Zenoh gives an obscure one."""
        if self.role not in ROLES:
            raise KeysError(f"unknown role {self.role!r} (roles: {', '.join(ROLES)})")
        needed = [self.ca, self.certificate, self.private_key, self.path(".password")]
        if self.role == ROUTER:
            needed.append(self.dictionary)
        for path in needed:
            if not path.is_file():
                raise KeysError(f"{path}: missing (create the folder with `fieldnav keys init {self.keys_dir}`)")

    @staticmethod
    def _read(path: Path) -> str:
        try:
            return path.read_text()
        except OSError as exc:
            raise KeysError(f"{path}: {exc.strerror}") from None


def _key(namespace: str, topic: Topic) -> str:
    return topic.key(namespace)


def acl_config(namespace: str = "") -> dict:
    """The router's ``access_control`` section, default deny, generated from the topic table.

    Flows are from the router's side: what a role sends arrives as ``ingress``, what it
    is sent leaves as ``egress``. A publisher also sees the subscribers' declarations
    (egress) so that its session knows someone listens. Each rule names whole topic
    keys (``robot/*/cmd``), never a wider pattern: Zenoh matches a message only when the
    rule's key expression includes the message's key, and the rules are tested
    (tests/test_security.py) exactly as generated here.
    """
    rules, policies = [], []
    for role in ROLES:
        if role == ROUTER:
            continue
        role_rules: list[str] = []

        def rule(name: str, messages: list[str], flow: str, keys: list[str]) -> None:
            if keys:
                rules.append({"id": f"{role}/{name}", "permission": "allow", "flows": [flow],
                              "messages": messages, "key_exprs": keys})
                role_rules.append(f"{role}/{name}")

        streams_out = [_key(namespace, t) for t in TOPICS if role in t.publishers and t.reply is None]
        streams_in = [_key(namespace, t) for t in TOPICS if role in t.subscribers and t.reply is None]
        asks = [_key(namespace, t) for t in TOPICS if role in t.publishers and t.reply is not None]
        answers = [_key(namespace, t) for t in TOPICS if role in t.subscribers and t.reply is not None]
        rule("publish", ["put", "delete"], "ingress", streams_out)
        rule("see-subscribers", ["declare_subscriber"], "egress", streams_out)
        rule("subscribe", ["declare_subscriber"], "ingress", streams_in)
        rule("receive", ["put", "delete"], "egress", streams_in)
        rule("ask", ["query"], "ingress", asks)
        rule("see-answerers", ["declare_queryable"], "egress", asks)
        rule("hear-answers", ["reply"], "egress", asks)
        rule("answer", ["declare_queryable", "reply"], "ingress", answers)
        rule("be-asked", ["query"], "egress", answers)
        # `@alive` is a verbatim chunk, which `**` does not match: it is named.
        alive = [f"{namespace}/{ALIVE}/**" if namespace else f"{ALIVE}/**"]
        rule("liveliness-in", list(LIVELINESS_MESSAGES), "ingress", alive)
        rule("liveliness-out", list(LIVELINESS_MESSAGES), "egress", alive)
        policies.append({"id": role, "rules": role_rules, "subjects": [role]})
    subjects = [{"id": role, "cert_common_names": [role], "usernames": [role]} for role in ROLES if role != ROUTER]
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def security_config(credentials: Credentials, *, router: bool, namespace: str = "") -> dict[str, object]:
    """Zenoh config entries (path -> JSON value) for a process holding ``credentials``."""
    credentials.check()
    config: dict[str, object] = {
        "transport/link/tls/root_ca_certificate": str(credentials.ca),
        "transport/link/tls/enable_mtls": True,
        "transport/link/tls/connect_certificate": str(credentials.certificate),
        "transport/link/tls/connect_private_key": str(credentials.private_key),
        "transport/auth/usrpwd/user": credentials.role,
        "transport/auth/usrpwd/password": credentials.password(),
    }
    if router:
        config.update({
            "transport/link/tls/listen_certificate": str(credentials.certificate),
            "transport/link/tls/listen_private_key": str(credentials.private_key),
            "transport/auth/usrpwd/dictionary_file": str(credentials.dictionary),
            "access_control": acl_config(namespace),
        })
    return config
