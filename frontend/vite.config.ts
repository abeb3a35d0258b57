// Vite build for the LabFleet web app. `npm run dev` proxies the API and the live view to
// the backend (or the mock in mock/server.mjs) at LABFLEET_API, default http://127.0.0.1:8000.
import { defineConfig } from "vite";
import preact from "@preact/preset-vite";

const backend = process.env.LABFLEET_API ?? "http://127.0.0.1:8000";

export default defineConfig({
  base: "/",
  plugins: [preact()],
  build: { outDir: "dist", emptyOutDir: true, sourcemap: false },
  server: {
    proxy: {
      "/api": { target: backend, ws: true, changeOrigin: true },
      "/live": { target: backend, ws: true, changeOrigin: true },
    },
  },
});
