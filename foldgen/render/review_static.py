"""The review page's inline style and scripts (kept as Python strings so the page stays one
self-contained file that works from ``file://``, and so an installed package carries them).

``EARLY_SCRIPT`` runs first in ``<head>``: it records script errors and ``console.error``
calls. ``SCRIPT`` (end of ``<body>``) does the sorting, filtering and the A/B viewer, and after
load sets on ``<body>``: ``data-images``, ``data-broken-images``, ``data-broken-list``,
``data-console-errors`` and ``data-ready="1"`` (what the headless browser test reads).
"""

STYLE = """
*{box-sizing:border-box}
body{font:13px/1.35 system-ui,sans-serif;margin:12px;color:#222;background:#f4f4f2;max-width:1376px}
h1{font-size:20px;margin:0 0 4px}h2{font-size:15px;margin:14px 0 6px}
code{font-size:12px}.small{font-size:11px;color:#666}
#filters{position:sticky;top:0;z-index:5;background:#f4f4f2;padding:6px 0;display:flex;gap:14px;
 align-items:center;flex-wrap:wrap;border-bottom:1px solid #ddd}
#filters select{font:inherit}
table.overview{border-collapse:collapse;width:100%;background:#fff}
.overview th,.overview td{border:1px solid #ddd;padding:3px 6px;vertical-align:middle}
.overview th{background:#eceae6;cursor:pointer;user-select:none;font-weight:600;white-space:nowrap}
.overview th.asc::after{content:" \\25B2"}.overview th.desc::after{content:" \\25BC"}
.overview td.params{max-width:300px;font-size:12px}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
td.flag{background:#fbe3e3;color:#a11;font-weight:600}td.good{color:#2e7d32}td.na,td.missing{color:#999}
img.mini{width:44px;height:44px;object-fit:cover;display:block}
.badge{display:inline-block;padding:1px 7px;border-radius:9px;font-size:12px;font-weight:600;
 color:#fff;background:#2e7d32;white-space:nowrap}
.badge.flagged{background:#c62828}.badge.partial{background:#b7791f}.badge.failed{background:#555}
.card{background:#fff;border:1px solid #ddd;border-radius:6px;margin:12px 0;padding:8px 10px}
.card>header{display:flex;flex-wrap:wrap;gap:6px 12px;align-items:center;margin-bottom:6px}
.card>header .vid{font-size:14px;font-weight:600}.card>header .params{color:#444}
.card>header .total{margin-left:auto;font-weight:600;font-size:14px}
.chip{background:#fbe3e3;color:#a11;border:1px solid #e8b4b4;border-radius:4px;padding:0 6px;
 font-weight:600}.chip .tolc{font-weight:400;color:#844}
.grid{display:grid;grid-template-columns:236px minmax(300px,1fr) 300px 300px;gap:14px}
img.turntable{width:236px;height:236px;object-fit:contain;display:block;background:#eee}
.previews{display:flex;gap:4px;margin-top:4px}.previews figure{margin:0;width:116px}
img.preview{width:116px;height:116px;object-fit:contain;display:block;background:#eee}
figcaption{font-size:11px;color:#555}
table.checks{border-collapse:collapse;width:100%}
.checks th{text-align:left;font-weight:600;padding:2px 6px 0 2px;white-space:nowrap}
.checks td{padding:2px 4px 0}.checks td.val{text-align:right;font-variant-numeric:tabular-nums;
 font-weight:600;white-space:nowrap}
.checks td.tol{color:#666;font-size:11px;white-space:nowrap}
.checks tr.flag th,.checks tr.flag td.val{color:#b71c1c}
.checks tr.flag{background:#fdeeee}.checks tr.na td.val{color:#888;font-weight:400}
.checks tr.detail td{font-size:11px;color:#777;padding:0 4px 3px;border-bottom:1px solid #f0f0f0}
.st{display:inline-block;width:16px;text-align:center;font-weight:700}
.st.ok{color:#2e7d32}.st.flag{color:#c62828}.st.na{color:#999}
.facts{font-size:11.5px;color:#444;margin:6px 0 0}
svg.plot{display:block;background:#fbfbfa;border:1px solid #eee;margin-bottom:6px}
svg text{font:10px system-ui,sans-serif;fill:#333}svg text.ptitle{font-size:11px;font-weight:600}
svg text.small{font-size:10px}svg text.tiny{font-size:8.5px;fill:#777}
svg text.halo{paint-order:stroke;stroke:#fbfbfa;stroke-width:3px;stroke-linejoin:round}
table.times{border-collapse:collapse;font-size:11px;width:100%}
.times th{text-align:left;font-weight:600;padding:0 4px 0 0;white-space:nowrap}
.times td{padding:0 4px;color:#555}
.plotnote{font-size:11px;color:#888;border:1px dashed #ccc;padding:6px;margin:0 0 6px}
.verdict{font-size:11.5px;margin:-2px 0 8px;color:#333}
.panels{display:flex;gap:8px;align-items:flex-start;margin-top:8px;flex-wrap:wrap}
.panels figure{margin:0}img.panel{width:190px;height:190px;object-fit:contain;display:block}
.panels .num{font-variant-numeric:tabular-nums;color:#333;font-weight:600}
.fars{display:grid;grid-template-columns:repeat(4,64px);gap:4px 6px;margin-left:8px}
.farhead{grid-column:1/-1;font-size:11px;color:#555;width:280px}
.fars img{width:64px;height:64px;image-rendering:pixelated;display:block}
.fars figcaption{font-size:10px;line-height:1.15}
.abbtns{display:flex;flex-direction:column;gap:4px;margin-left:auto}
.abbtn,#ab button{font:inherit;font-size:12px;padding:2px 8px;cursor:pointer}
.sheet img{width:100%;max-width:1356px}
.error{color:#a11;margin:4px 0}
#failed{background:#fff;border:1px solid #ddd;border-radius:6px;padding:4px 10px;margin-top:12px}
#failed ul{margin:4px 0;padding-left:18px}#failed li{margin:3px 0}
#ab{background:#fff;border:1px solid #bbb;border-radius:6px;padding:8px 12px;max-width:96vw}
#ab::backdrop{background:rgba(0,0,0,.45)}
.abhead{display:flex;justify-content:space-between;align-items:center;margin-bottom:6px;font-size:14px}
#ab-open{font:inherit;font-size:12px;padding:2px 10px;cursor:pointer;margin-left:auto}
#ab .abctl{display:flex;gap:10px;align-items:center;flex-wrap:wrap;margin-bottom:6px}
#ab select{font:inherit;max-width:360px}
.abrow{display:flex;gap:14px;align-items:flex-start}
.abview{position:relative;width:384px;height:384px;background:#eee;overflow:hidden;cursor:ew-resize;
 flex:none}
.abview img{position:absolute;left:0;top:0;width:100%;height:100%;object-fit:contain}
.abtop{position:absolute;inset:0}
.abline{position:absolute;top:0;bottom:0;width:2px;background:#fff;box-shadow:0 0 2px #000;
 pointer-events:none}
.ablabel{position:absolute;top:4px;font-size:11px;background:rgba(0,0,0,.6);color:#fff;
 padding:1px 5px;border-radius:3px;max-width:48%;overflow:hidden;white-space:nowrap}
.ablabel.a{left:4px}.ablabel.b{right:4px}
.abrow figure{margin:0;width:384px}
.abrow figure img{width:384px;height:384px;object-fit:contain;background:#eee;display:block}
.px{image-rendering:pixelated}
.hidden{display:none!important}
"""

EARLY_SCRIPT = """
window.__reviewErrors=[];
window.addEventListener('error',function(ev){
  if(ev.target&&ev.target!==window&&ev.target.tagName)return;   // resource errors: counted apart
  window.__reviewErrors.push(String(ev.message||ev.error));
},true);
(function(){var ce=console.error;console.error=function(){
  window.__reviewErrors.push(Array.prototype.map.call(arguments,String).join(' '));
  return ce.apply(console,arguments);};})();
"""

SCRIPT = """
(function(){
  var $=function(s,r){return (r||document).querySelector(s);};
  var $$=function(s,r){return Array.prototype.slice.call((r||document).querySelectorAll(s));};
  // Sorting the overview: numbers numerically, missing last; the cards follow the rows.
  function key(td){var s=td.getAttribute('data-sort');if(s===null)s=td.textContent;
    if(s==='')return null;var x=Number(s);return isNaN(x)?s.toLowerCase():x;}
  var table=$('table.overview'),cards=$('#cards');
  if(table){$$('th',table).forEach(function(th,col){
    th.addEventListener('click',function(){
      var body=table.tBodies[0],rows=Array.prototype.slice.call(body.rows);
      var asc=!th.classList.contains('asc');
      $$('th',table).forEach(function(h){h.classList.remove('asc','desc');});
      th.classList.add(asc?'asc':'desc');
      rows.sort(function(a,b){var x=key(a.cells[col]),y=key(b.cells[col]);
        if(x===null)return y===null?0:1;if(y===null)return -1;
        if(x<y)return asc?-1:1;if(x>y)return asc?1:-1;return 0;});
      rows.forEach(function(r){body.appendChild(r);
        var c=document.getElementById('v-'+r.getAttribute('data-vid'));
        if(c&&cards&&c.tagName==='ARTICLE')cards.appendChild(c);});
    });});}
  // Filters: status and each parameter; rows and cards alike.
  function applyFilters(){
    var st=$('#f-status')?$('#f-status').value:'',want={};
    $$('select.f-param').forEach(function(s){if(s.value)want[s.getAttribute('data-param')]=s.value;});
    var shown=0,all=0;
    $$('[data-vid][data-status]').forEach(function(el){
      var p={};try{p=JSON.parse(el.getAttribute('data-params')||'{}');}catch(err){}
      var ok=!st||el.getAttribute('data-status')===st;
      for(var k in want){if(p[k]!==want[k])ok=false;}
      el.classList.toggle('hidden',!ok);
      if(el.tagName==='TR'){all++;if(ok)shown++;}
    });
    var c=$('#f-count');if(c)c.textContent='showing '+shown+' of '+all+' variants';
    document.body.setAttribute('data-shown',String(shown));
  }
  $$('#filters select').forEach(function(s){s.addEventListener('change',applyFilters);});
  applyFilters();
  // A/B viewer: image A over image B, A shown left of the wipe line.
  var view=$('#ab-view');
  if(view){
    var selA=$('#ab-a'),selB=$('#ab-b'),wipe=$('#ab-wipe'),diffBox=$('#ab-diff');
    function opt(sel){return sel.options[sel.selectedIndex];}
    function setImg(id,sel){var o=opt(sel);$$('img.'+id).forEach(function(im){
      im.src=o.value;im.alt=o.textContent;im.classList.toggle('px',o.getAttribute('data-px')==='1');});
      $$('.ablabel.'+id+',.abcap.'+id).forEach(function(l){l.textContent=id.toUpperCase()+': '+o.textContent;});}
    function setWipe(){var x=Number(wipe.value);
      var top=$('#ab-top'),line=$('.abline',view);
      if(diffBox.checked){top.style.clipPath='none';top.style.mixBlendMode='difference';
        line.style.display='none';}
      else{top.style.mixBlendMode='normal';top.style.clipPath='inset(0 '+(100-x)+'% 0 0)';
        line.style.display='';line.style.left='calc('+x+'% - 1px)';}
      view.setAttribute('data-wipe',String(x));}
    function refresh(){setImg('a',selA);setImg('b',selB);setWipe();}
    selA.addEventListener('change',refresh);selB.addEventListener('change',refresh);
    wipe.addEventListener('input',setWipe);diffBox.addEventListener('change',setWipe);
    $('#ab-swap').addEventListener('click',function(){var i=selA.selectedIndex;
      selA.selectedIndex=selB.selectedIndex;selB.selectedIndex=i;refresh();});
    var drag=false;
    function fromMouse(ev){var r=view.getBoundingClientRect();
      wipe.value=String(Math.round(100*Math.min(1,Math.max(0,(ev.clientX-r.left)/r.width))));setWipe();}
    view.addEventListener('mousedown',function(ev){drag=true;fromMouse(ev);});
    window.addEventListener('mouseup',function(){drag=false;});
    view.addEventListener('mousemove',function(ev){if(drag)fromMouse(ev);});
    function pick(sel,src){for(var i=0;i<sel.options.length;i++){
      if(sel.options[i].value===src){sel.selectedIndex=i;return;}}}
    $$('.abbtn').forEach(function(b){b.addEventListener('click',function(){
      pick(selA,b.getAttribute('data-a'));pick(selB,b.getAttribute('data-b'));refresh();
      openAB();});});
    var dlg=$('#ab');
    function openAB(){if(!dlg.open){if(dlg.showModal)dlg.showModal();else dlg.setAttribute('open','');}}
    $('#ab-open').addEventListener('click',openAB);
    $('#ab-close').addEventListener('click',function(){if(dlg.close)dlg.close();else dlg.removeAttribute('open');});
    refresh();
  }else if($('#ab-open')){$('#ab-open').disabled=true;}
  window.addEventListener('load',function(){
    var imgs=Array.prototype.slice.call(document.images);
    var broken=imgs.filter(function(i){return !(i.complete&&i.naturalWidth>0);});
    document.body.setAttribute('data-images',String(imgs.length));
    document.body.setAttribute('data-broken-images',String(broken.length));
    document.body.setAttribute('data-broken-list',broken.map(function(i){return i.getAttribute('src');}).join(' '));
    document.body.setAttribute('data-console-errors',String(window.__reviewErrors.length));
    document.body.setAttribute('data-console-list',window.__reviewErrors.join(' | '));
    document.body.setAttribute('data-ready','1');
  });
})();
"""
