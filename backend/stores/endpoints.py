"""Store routes: list, detail with zones, floor plan and zone map images."""

from __future__ import annotations

from fastapi import APIRouter, File, Form, HTTPException, UploadFile
from fastapi.responses import FileResponse

from backend.api.deps import DbSession, SettingsDep
from backend.modelversions.service import get_active_model_version
from backend.stores import service
from backend.stores.models import Store
from backend.stores.schemas import StoreCreate, StoreOut, ZoneIn, ZoneOut

router = APIRouter(prefix="/api/stores", tags=["stores"])


def to_out(db: DbSession, store: Store) -> StoreOut:
    return StoreOut(
        id=store.id,
        name=store.name,
        width_m=store.width_m,
        height_m=store.height_m,
        floorplan_url=f"/api/stores/{store.id}/floorplan.png" if store.floorplan_file else None,
        zones_image_url=f"/api/stores/{store.id}/zones.png" if store.zones_image_file else None,
        floorplan_pixel_to_metre=store.floorplan_pixel_to_metre,
        obstacles=store.obstacles,
        zones=[ZoneOut.model_validate(z) for z in store.zones],
        has_model=get_active_model_version(db, store_id=store.id) is not None,
    )


@router.get("", response_model=list[StoreOut])
def list_stores(db: DbSession) -> list[StoreOut]:
    """All stores with their zones."""
    return [to_out(db, s) for s in service.list_stores(db)]


@router.get("/{store_id}", response_model=StoreOut)
def get_store(store_id: str, db: DbSession) -> StoreOut:
    """One store with its zones and floor plan transform."""
    store = service.get_store(db, store_id)
    if store is None:
        raise HTTPException(404, f"no store {store_id!r}")
    return to_out(db, store)


def _image(db: DbSession, settings: SettingsDep, store_id: str, attr: str) -> FileResponse:
    store = service.get_store(db, store_id)
    name = getattr(store, attr) if store else None
    if store is None or not name:
        raise HTTPException(404, "no such image")
    path = service.store_dir(settings.stores_dir, store.id) / name
    if not path.is_file():
        raise HTTPException(404, "image file missing")
    return FileResponse(path, media_type="image/png", headers={"Cache-Control": "max-age=300"})


@router.get("/{store_id}/floorplan.png", response_class=FileResponse)
def floorplan(store_id: str, db: DbSession, settings: SettingsDep) -> FileResponse:
    """The top-down floor plan image."""
    return _image(db, settings, store_id, "floorplan_file")


@router.get("/{store_id}/zones.png", response_class=FileResponse)
def zones_image(store_id: str, db: DbSession, settings: SettingsDep) -> FileResponse:
    """The zone map image."""
    return _image(db, settings, store_id, "zones_image_file")


MAX_FLOORPLAN_BYTES = 20 * 1024 * 1024


@router.post("", response_model=StoreOut, status_code=201)
def create_store(body: StoreCreate, db: DbSession, settings: SettingsDep) -> StoreOut:
    """Create a store (size in metres, optional zones; one whole-store zone otherwise)."""
    try:
        store = service.create_store(
            db,
            stores_root=settings.stores_dir,
            slug=body.slug,
            name=body.name,
            width_m=body.width_m,
            height_m=body.height_m,
            zones=[z.model_dump() for z in body.zones] if body.zones else None,
        )
    except ValueError as exc:
        raise HTTPException(409 if "already exists" in str(exc) else 422, str(exc)) from exc
    return to_out(db, store)


@router.put("/{store_id}/zones", response_model=StoreOut)
def put_zones(store_id: str, zones: list[ZoneIn], db: DbSession, settings: SettingsDep) -> StoreOut:
    """Replace the store's zones (zone_index 0..n-1, polygons in metres)."""
    _exists(db, store_id)
    try:
        store = service.set_zones(
            db,
            stores_root=settings.stores_dir,
            store_id=store_id,
            zones=[z.model_dump() for z in zones],
        )
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from exc
    return to_out(db, store)


@router.put("/{store_id}/floorplan", response_model=StoreOut)
async def put_floorplan(
    store_id: str,
    db: DbSession,
    settings: SettingsDep,
    file: UploadFile = File(...),
    width_m: float | None = Form(None, gt=0, le=1000),
    height_m: float | None = Form(None, gt=0, le=1000),
) -> StoreOut:
    """Upload the floor plan image; it spans the store (width_m x height_m sets the scale)."""
    _exists(db, store_id)
    data = await file.read(MAX_FLOORPLAN_BYTES + 1)
    if len(data) > MAX_FLOORPLAN_BYTES:
        raise HTTPException(413, "the floor plan image is larger than 20 MB")
    try:
        store = service.set_floorplan(
            db,
            stores_root=settings.stores_dir,
            store_id=store_id,
            image=data,
            width_m=width_m,
            height_m=height_m,
        )
    except ValueError as exc:
        raise HTTPException(422, str(exc)) from exc
    return to_out(db, store)


def _exists(db: DbSession, store_id: str) -> None:
    if service.get_store(db, store_id) is None:
        raise HTTPException(404, f"no store {store_id!r}")
