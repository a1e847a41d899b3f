import { defineConfig } from "vite";

// Preact through the built-in JSX transform: no Babel preset needed.
export default defineConfig({
  oxc: { jsx: { runtime: "automatic", importSource: "preact" } },
  build: {
    outDir: "dist",
    emptyOutDir: true,
    chunkSizeWarningLimit: 5000,
  },
  server: {
    proxy: { "/api": "http://127.0.0.1:8000" },
  },
});
