// Video upload over XMLHttpRequest (fetch has no upload progress events).
// The server deduplicates by sha256, so retrying after a dropped connection
// never stores the video twice: a retry of bytes it already has answers 200.
import { csrfToken, errorText, type UploadOut } from "./client";

export interface UploadRequest {
  file: File;
  storeId: string;
  recordedAt?: string;
}

export interface UploadCallbacks {
  onProgress(loaded: number, total: number): void;
  onRetry(attempt: number, delayS: number, reason: string): void;
}

export class UploadFailed extends Error {
  constructor(
    message: string,
    readonly status: number,
  ) {
    super(message);
  }
}

const RETRY_DELAYS_S = [1, 2, 4, 8, 16];

function sendOnce(req: UploadRequest, cb: UploadCallbacks, signal?: AbortSignal) {
  return new Promise<UploadOut>((resolve, reject) => {
    const xhr = new XMLHttpRequest();
    xhr.open("POST", "/api/videos");
    xhr.withCredentials = true;
    const token = csrfToken();
    if (token) xhr.setRequestHeader("X-CSRF-Token", token);
    xhr.upload.onprogress = (e) => cb.onProgress(e.loaded, e.lengthComputable ? e.total : req.file.size);
    xhr.onload = () => {
      let body: unknown;
      try {
        body = JSON.parse(xhr.responseText);
      } catch {
        body = xhr.responseText;
      }
      if (xhr.status === 200 || xhr.status === 201) resolve(body as UploadOut);
      else reject(new UploadFailed(errorText(body, xhr.status), xhr.status));
    };
    // status 0: the connection dropped or the server is unreachable: retryable
    xhr.onerror = () => reject(new UploadFailed("the connection dropped during the upload", 0));
    xhr.ontimeout = () => reject(new UploadFailed("the upload timed out", 0));
    xhr.onabort = () => reject(new UploadFailed("the upload was cancelled", -1));
    signal?.addEventListener("abort", () => xhr.abort());
    const form = new FormData();
    form.append("store_id", req.storeId);
    if (req.recordedAt) form.append("recorded_at", req.recordedAt);
    form.append("file", req.file, req.file.name);
    xhr.send(form);
  });
}

function retryable(status: number): boolean {
  return status === 0 || status === 408 || status === 429 || status === 502 || status === 503 || status === 504;
}

/** Upload one file, retrying network failures with backoff; resolves with the server's answer. */
export async function uploadVideo(
  req: UploadRequest,
  cb: UploadCallbacks,
  signal?: AbortSignal,
): Promise<UploadOut> {
  for (let attempt = 0; ; attempt++) {
    try {
      return await sendOnce(req, cb, signal);
    } catch (e) {
      const err = e instanceof UploadFailed ? e : new UploadFailed(String(e), 0);
      if (!retryable(err.status) || attempt >= RETRY_DELAYS_S.length || signal?.aborted) throw err;
      const delay = RETRY_DELAYS_S[attempt];
      cb.onRetry(attempt + 1, delay, err.message);
      await new Promise((r) => setTimeout(r, delay * 1000));
    }
  }
}
