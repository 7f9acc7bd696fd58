// The operator UI's build: one page, its scripts and styles under /assets/ with content
// hashes in their names (the daemon embeds web/dist and serves them as immutable).
//
// `FLIGHTD_URL=http://127.0.0.1:8080 npm run dev` serves the page from vite (reloading on
// every edit) and passes the API's routes to that daemon, for working on the page without
// rebuilding flightd.
import { defineConfig } from 'vite';

const API = ['/health', '/status', '/missions', '/scenes', '/jobs', '/plans', '/flights', '/flight', '/events', '/vehicle'];
const daemon = process.env.FLIGHTD_URL;

export default defineConfig({
  base: '/',
  build: {
    outDir: 'dist',
    emptyOutDir: true,
    assetsInlineLimit: 0,
    chunkSizeWarningLimit: 1000,
  },
  server: daemon ? { proxy: Object.fromEntries(API.map((p) => [p, { target: daemon, changeOrigin: true }])) } : {},
});
