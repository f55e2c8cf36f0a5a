"""Authentication and team scoping over HTTP, on both backends."""

from __future__ import annotations

import re

PUBLIC = {("POST", "/api/auth/login"), ("GET", "/api/health")}


def _concrete(path: str) -> str:
    return re.sub(r"\{[^}]+\}", "1", path)


def test_every_api_route_but_login_and_health_requires_a_token(app, client):
    checked = 0
    for path, operations in app.openapi()["paths"].items():
        for method in (m.upper() for m in operations):
            if (method, path) in PUBLIC:
                continue
            r = client.request(method, _concrete(path), json={})
            assert r.status_code == 401, f"{method} {path} -> {r.status_code}"
            assert r.headers["content-type"].startswith("application/problem+json")
            assert r.headers.get("www-authenticate", "").startswith("Bearer")
            checked += 1
    assert checked >= 8


def test_wrong_password_and_garbage_tokens_are_401(client, coach):
    r = client.post("/api/auth/login", json={"email": coach.email, "password": "wrong-password"})
    assert r.status_code == 401
    r = client.get("/api/me", headers={"Authorization": "Bearer sls_not-a-real-token"})
    assert r.status_code == 401
    assert client.get("/api/me", headers=coach.headers).json()["email"] == coach.email


def test_login_is_case_insensitive_on_email(client, coach):
    r = client.post(
        "/api/auth/login", json={"email": coach.email.upper(), "password": coach.password}
    )
    assert r.status_code == 200


def test_api_token_for_scripts_works_until_revoked(client, coach):
    r = client.post("/api/tokens", json={"name": "notebook"}, headers=coach.headers)
    assert r.status_code == 201
    created = r.json()
    script = {"Authorization": f"Bearer {created['token']}"}
    assert client.get("/api/me", headers=script).json()["email"] == coach.email
    listed = client.get("/api/tokens", headers=coach.headers).json()
    assert [t["name"] for t in listed] == ["notebook"]
    assert "token" not in listed[0]  # the secret is shown once only
    assert client.delete(f"/api/tokens/{created['id']}", headers=coach.headers).status_code == 204
    assert client.get("/api/me", headers=script).status_code == 401


def test_tokens_are_stored_only_as_hmac(client, coach, deployment):
    from sqlalchemy import select

    from backend.db.engine import session_scope
    from backend.db.models import ApiToken

    with session_scope(deployment.effective_database_url) as db:
        hashes = db.scalars(select(ApiToken.token_hash).where(ApiToken.team_id == coach.team_id))
        assert coach.token not in set(hashes)


ATHLETE = {"name": "Cyclist X", "sex": "male", "height_m": 1.83, "mass_kg": 92.0}


def test_coach_cannot_see_or_change_another_teams_athlete(client, coach, other_coach):
    r = client.post("/api/athletes", json=ATHLETE, headers=coach.headers)
    assert r.status_code == 201, r.text
    aid = r.json()["id"]
    assert client.get(f"/api/athletes/{aid}", headers=coach.headers).status_code == 200
    for method in ("GET", "PATCH", "DELETE"):
        body = {"name": "stolen"} if method == "PATCH" else None
        r = client.request(method, f"/api/athletes/{aid}", json=body, headers=other_coach.headers)
        assert r.status_code == 404, method
    names = [
        a["name"] for a in client.get("/api/athletes", headers=other_coach.headers).json()["items"]
    ]
    assert "Cyclist X" not in names
    assert client.get(f"/api/athletes/{aid}", headers=coach.headers).json()["name"] == "Cyclist X"


def test_athlete_crud_validation_and_pagination(client, coach):
    bad = client.post("/api/athletes", json={**ATHLETE, "height_m": 18.3}, headers=coach.headers)
    assert bad.status_code == 422
    assert bad.headers["content-type"].startswith("application/problem+json")
    assert "height_m" in bad.json()["detail"]
    ids = [
        client.post(
            "/api/athletes", json={**ATHLETE, "name": f"A{i}"}, headers=coach.headers
        ).json()["id"]
        for i in range(3)
    ]
    page = client.get("/api/athletes?limit=2&offset=1", headers=coach.headers).json()
    assert page["total"] == 3 and page["limit"] == 2
    assert [a["id"] for a in page["items"]] == ids[1:3]
    r = client.patch(f"/api/athletes/{ids[0]}", json={"mass_kg": 88.5}, headers=coach.headers)
    assert r.json()["mass_kg"] == 88.5 and r.json()["name"] == "A0"
    assert client.delete(f"/api/athletes/{ids[0]}", headers=coach.headers).status_code == 204
    assert client.get(f"/api/athletes/{ids[0]}", headers=coach.headers).status_code == 404


def test_admin_adds_coaches_to_their_own_team_only(client, coach, deployment):
    from backend.db.engine import session_scope
    from backend.db.models import Role, User

    r = client.post(
        "/api/team/users",
        headers=coach.headers,
        json={"email": "new@example.org", "password": "long-enough-1"},
    )
    assert r.status_code == 403  # a coach is not an admin
    with session_scope(deployment.effective_database_url) as db:
        db.get(User, client.get("/api/me", headers=coach.headers).json()["id"]).role = Role.admin
    email = f"assistant-{coach.team_id}@example.org"
    r = client.post(
        "/api/team/users",
        headers=coach.headers,
        json={"email": email, "password": "long-enough-1", "name": "Assistant"},
    )
    assert r.status_code == 201 and r.json()["team_id"] == coach.team_id
    team = client.get("/api/team", headers=coach.headers).json()
    assert {m["email"] for m in team["members"]} == {coach.email, email}
    dup = client.post(
        "/api/team/users", headers=coach.headers, json={"email": email, "password": "long-enough-1"}
    )
    assert dup.status_code == 409
    login = client.post("/api/auth/login", json={"email": email, "password": "long-enough-1"})
    assert login.status_code == 200


def _client_from(app, address: str):  # noqa: ANN001, ANN202
    from fastapi.testclient import TestClient

    return TestClient(app, client=(address, 40000))


def test_repeated_failed_logins_are_refused_for_a_while(app, coach):
    """50 wrong passwords in 15 s, then the right one worked. Now: 10 failures per account
    (from any address) or per address (for any account) within 15 min answer 429 with
    Retry-After, the right password included."""
    with _client_from(app, "198.51.100.7") as c:
        for _ in range(10):
            r = c.post("/api/auth/login", json={"email": coach.email, "password": "not-this-one!"})
            assert r.status_code == 401
        right = {"email": coach.email, "password": coach.password}
        locked = c.post("/api/auth/login", json=right)
        assert locked.status_code == 429
        assert 0 < int(locked.headers["retry-after"]) <= 15 * 60
    with _client_from(app, "198.51.100.8") as c:  # the account, from elsewhere
        assert c.post("/api/auth/login", json=right).status_code == 429
    with _client_from(app, "198.51.100.9") as c:  # one address trying many accounts
        for k in range(10):
            c.post(
                "/api/auth/login", json={"email": f"x{k}@example.org", "password": "guess-123456"}
            )
        r = c.post("/api/auth/login", json={"email": "other@example.org", "password": "x" * 12})
        assert r.status_code == 429


def test_an_unknown_email_costs_a_password_check(client, coach, monkeypatch):
    """A known email answered in 200 ms, an unknown one in 3 ms: emails could be enumerated.
    Now both verify a password hash (the same argon2id work)."""
    from backend.auth import passwords

    calls = []
    real = passwords._hasher

    class Counting:
        def verify(self, h, p):  # noqa: ANN001, ANN202
            calls.append(h)
            return real.verify(h, p)

    monkeypatch.setattr(passwords, "_hasher", Counting())
    for email in (coach.email, "nobody-here@example.org"):
        r = client.post("/api/auth/login", json={"email": email, "password": "wrong-password"})
        assert r.status_code == 401 and r.json()["detail"] == "Wrong email or password."
    assert len(calls) == 2  # one verification each, known or not


def test_weak_passwords_are_refused_with_the_reason(client, coach, deployment):
    from backend.db.engine import session_scope
    from backend.db.models import Role, User

    with session_scope(deployment.effective_database_url) as db:
        db.get(User, client.get("/api/me", headers=coach.headers).json()["id"]).role = Role.admin
    email = f"new-{coach.team_id}@example.org"
    for weak, why in [
        ("12345678", "at least 12"),
        (" " * 12, "different characters"),
        ("aaaaaaaaaaaa", "different characters"),
        (f"new-{coach.team_id}-secret", "email"),
    ]:
        r = client.post(
            "/api/team/users", headers=coach.headers, json={"email": email, "password": weak}
        )
        assert r.status_code == 422, (weak, r.status_code)
        assert why in r.text, (weak, r.text)
    ok = client.post(
        "/api/team/users",
        headers=coach.headers,
        json={"email": email, "password": "tandem-velodrome-9"},
    )
    assert ok.status_code == 201, ok.text


def test_logout_revokes_the_login_token_at_once(client, coach):
    assert client.post("/api/auth/logout", headers=coach.headers).status_code == 204
    assert client.get("/api/me", headers=coach.headers).status_code == 401


def test_an_email_of_another_team_is_not_revealed(client, coach, other_coach, deployment):
    from backend.db.engine import session_scope
    from backend.db.models import Role, User

    with session_scope(deployment.effective_database_url) as db:
        db.get(User, client.get("/api/me", headers=coach.headers).json()["id"]).role = Role.admin
    body = {"email": other_coach.email, "password": "tandem-velodrome-9"}
    r = client.post("/api/team/users", headers=coach.headers, json=body)
    assert r.status_code == 409
    assert other_coach.email not in r.text and "exist" not in r.text


def test_a_team_admin_changes_roles_and_removes_access(client, coach, other_coach, deployment):
    from backend.db.engine import session_scope
    from backend.db.models import Role, User

    me = client.get("/api/me", headers=coach.headers).json()["id"]
    with session_scope(deployment.effective_database_url) as db:
        db.get(User, me).role = Role.admin
    email = f"member-{coach.team_id}@example.org"
    body = {"email": email, "password": "tandem-velodrome-9"}
    member = client.post("/api/team/users", headers=coach.headers, json=body).json()
    token = client.post("/api/auth/login", json={"email": email, "password": body["password"]})
    member_headers = {"Authorization": f"Bearer {token.json()['access_token']}"}
    url = f"/api/team/users/{member['id']}"
    r = client.patch(url, headers=coach.headers, json={"role": "admin"})
    assert r.status_code == 200 and r.json()["role"] == "admin"
    r = client.patch(url, headers=coach.headers, json={"is_active": False})
    assert r.status_code == 200 and r.json()["is_active"] is False
    assert client.get("/api/me", headers=member_headers).status_code == 401  # at once
    assert (
        client.post(
            "/api/auth/login", json={"email": email, "password": body["password"]}
        ).status_code
        == 401
    )
    # not one's own account, not another team's member, not as a plain coach
    assert (
        client.patch(
            f"/api/team/users/{me}", headers=coach.headers, json={"role": "coach"}
        ).status_code
        == 409
    )
    rival = client.get("/api/me", headers=other_coach.headers).json()["id"]
    assert (
        client.patch(
            f"/api/team/users/{rival}", headers=coach.headers, json={"is_active": False}
        ).status_code
        == 404
    )
    assert (
        client.patch(url, headers=other_coach.headers, json={"is_active": True}).status_code == 403
    )
