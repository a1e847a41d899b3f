"""What the frontend offers a role comes from the same policy the API enforces."""

from __future__ import annotations

from fastapi.testclient import TestClient

from tests.accounts.helpers import STORE_ID, login

# A request per permission that needs exactly that permission.
PROBES = {
    "view": ("GET", f"/api/analytics/dwell?store_id={STORE_ID}"),
    "sessions": ("GET", "/api/sessions"),
    "export": ("GET", f"/api/analytics/export/dwell.csv?store_id={STORE_ID}"),
    "upload": ("POST", "/api/videos"),
    "setup": ("POST", "/api/stores"),
}


def test_each_role_is_offered_exactly_what_the_api_lets_it_do(client: TestClient) -> None:
    for role in ("admin", "manager", "analyst", "uploader"):
        client.cookies.clear()
        csrf = login(client, role)
        me = client.get("/api/auth/me")
        assert me.status_code == 200
        table = me.json()["permissions"]
        assert set(table) == set(PROBES)
        for perm, (method, url) in PROBES.items():
            offered = role in table[perm]
            r = client.request(method, url, headers={"X-CSRF-Token": csrf})
            # 403 = the policy refused; anything else (200, 404, 422) got past the role check
            assert (r.status_code != 403) == offered, (role, perm, r.status_code, r.text[:200])


def test_the_mapping_pages_admin_controls_follow_the_setup_permission() -> None:
    """The mapping page shows its changes (upload, points, drag / turn / mirror, accept, switch
    the model version) to the roles with "setup"; the API must allow exactly those roles."""
    from backend.api.security import PERMISSION_ROUTES, POLICY, policy_for

    setup = policy_for(*PERMISSION_ROUTES["setup"])
    gated = [
        (m, p)
        for (m, p) in POLICY
        if m == "POST" and p.startswith("/api/stores/{store_id}/") and "/m" in p
    ]
    assert ("POST", "/api/stores/{store_id}/models/{version}/activate") in gated
    assert ("POST", "/api/stores/{store_id}/mapping/pieces/{piece_id}/transform") in gated
    assert all(POLICY[k] == setup for k in gated), gated
