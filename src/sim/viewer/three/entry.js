// The parts of three.js the footfall viewer uses to draw skinned glTF characters.
export { WebGLRenderer, Scene, PerspectiveCamera, HemisphereLight, DirectionalLight, Group, Color, SRGBColorSpace, TextureLoader } from "three";
export { GLTFLoader } from "three/examples/jsm/loaders/GLTFLoader.js";
export { clone as cloneSkinned } from "three/examples/jsm/utils/SkeletonUtils.js";
