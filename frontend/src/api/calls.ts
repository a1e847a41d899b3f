// Calls that need more than one line of openapi-fetch: auth, frames, store setup, 3D scene.
// Still fully typed by the generated schema; each answers "missing" on 404 so an
// older server shows an empty state instead of crashing the page.
import { api, load, type Schemas, type Zone } from "./client";

export type Role = Schemas["Role"];
export type User = Schemas["MeOut"];
export type Frame = Schemas["FrameOut"];
export type ZoneIn = Schemas["ZoneIn"];

export const calls = {
  me: () => load(() => api.GET("/api/auth/me")),
  login: (username: string, password: string) =>
    load(() => api.POST("/api/auth/login", { body: { username, password } })),
  logout: () => load(() => api.POST("/api/auth/logout")),
  frames: (sessionId: string) =>
    load(() => api.GET("/api/sessions/{session_id}/frames", { params: { path: { session_id: sessionId } } })),
  scene: (sessionId: string) =>
    load(() => api.POST("/api/sessions/{session_id}/scene", { params: { path: { session_id: sessionId } } })),
  createStore: (body: Schemas["StoreCreate"]) => load(() => api.POST("/api/stores", { body })),
  putFloorplan: (storeId: string, file: File, widthM: number, heightM: number) =>
    load(() =>
      api.PUT("/api/stores/{store_id}/floorplan", {
        params: { path: { store_id: storeId } },
        // the generated body type says `file: string` (binary); the wire form is multipart
        body: { file: "", width_m: widthM, height_m: heightM },
        bodySerializer: () => {
          const fd = new FormData();
          fd.append("file", file, file.name);
          fd.append("width_m", String(widthM));
          fd.append("height_m", String(heightM));
          return fd;
        },
      }),
    ),
  putZones: (storeId: string, zones: Zone[]) =>
    load(() =>
      api.PUT("/api/stores/{store_id}/zones", {
        params: { path: { store_id: storeId } },
        body: zones.map((z) => ({ ...z, polygon: z.polygon.map(([x, y]) => [x, y] as [number, number]) })),
      }),
    ),
};
